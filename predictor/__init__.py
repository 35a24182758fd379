"""Trajectory forecasting for crowdenv: the Social-Implicit forecaster and constant velocity.

Kept import-light: ``import predictor.metrics`` must not pull in torch or the model code; the
names below are imported lazily on first access.

Public API (what the environment calls)::

    from predictor import ConstantVelocityPredictor, Forecaster, load_official, load_pretrained

    fc = load_pretrained("eth")             # our weights, trained with the ETH scene held out
    fc = load_official("eth")               # the authors' checkpoint (zones="reference")
    cv = ConstantVelocityPredictor(0.3)     # constant velocity with 0.3 m/s velocity noise
    samples = fc.predict(histories, num_samples, rng)

``Forecaster.predict(histories, num_samples, rng) -> np.ndarray``: ``histories`` (N, 8, 2)
absolute positions [m], 0.4 s apart, the last row the current position; returns
(N, 12, S, 2) float32 future positions [m] (0.4 s, ..., 4.8 s ahead). ``rng`` is a
``numpy.random.Generator``, a ``torch.Generator`` or an int seed (same seed, same output).
N = 0 gives an empty (0, 12, S, 2) array. Non-finite input or a wrong shape raises
``ValueError``. The model runs in float32 on the CPU.

Outside forecasters: :mod:`predictor.contract` states the one contract every forecaster
keeps (:class:`ForecasterProtocol`, :data:`MAX_SAMPLES`, :func:`check_forecast`), and
:mod:`predictor.plugins` builds one named by an entry point in the group ``crowdenv.forecasters``
or by an import path ``"package.module:factory"`` (:func:`make_plugin`).

Subpackages: :mod:`predictor.metrics` (ADE/FDE, AMD/AMV, KDE NLL; numpy only),
:mod:`predictor.training` (training and the corrections chosen on validation) and
:mod:`predictor.evaluation` (Table 1 and the online protocol); the inference modules never
import the last two.
"""

from __future__ import annotations

from typing import Any

#: module -> the public names it defines (imported on first access)
_LAZY_MODULES = {
    "predictor.model": ("SocialImplicit",),
    "predictor.inference": ("Forecaster", "load_pretrained", "load_official", "predict_samples"),
    "predictor.constant_velocity": ("ConstantVelocityPredictor", "StaticPredictor"),
    "predictor.contract": ("MAX_SAMPLES", "ForecasterProtocol", "check_forecast", "check_num_samples"),
    "predictor.plugins": ("ENTRY_POINT_GROUP", "installed_plugins", "make_plugin"),
}
_LAZY = {name: module for module, names in _LAZY_MODULES.items() for name in names}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'predictor' has no attribute {name!r}")
