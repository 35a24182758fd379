"""Inference API: :class:`Forecaster` (numpy sampling on a weight snapshot) and the loaders of
our shipped weights and of the authors' checkpoints."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from crowdenv.data import official_checkpoint_path
from predictor.constant_velocity import lead_times
from predictor.history import DT
from predictor.model import SocialImplicit, ZoneMode, noise_sigmas_for
from predictor.sampler import SceneSampler, numba_kernels


class Forecaster:
    """Sample future positions of N agents with a Social-Implicit model (float32, CPU).

    ``predict(histories, num_samples, rng)`` takes absolute histories (N, 8, 2) [m], 0.4 s
    apart (last row = current position) and returns (N, 12, S, 2) float32 positions [m] at
    0.4 s, ..., 4.8 s ahead. All N agents form one scene (they interact in the global stream).
    The noise is drawn from ``rng`` (a numpy Generator, a torch Generator or an int seed).
    Sampling runs in numpy (:class:`predictor.sampler.SceneSampler`) on a snapshot of the
    weights taken here: call :meth:`refresh` after changing the model's parameters.

    The corrections below are per *observed-frame bin* (an agent seen ``n`` frames reads entry
    ``n - 1``; the counts come as ``predict(..., observed=)``, histories padded by
    :mod:`predictor.history`; ``observed=None`` reads bin 8, full histories, for everyone). The
    shipped weights store them in their meta (chosen on each split's online validation points
    by :mod:`predictor.training.calibrate`); the official checkpoints have none.

    ``observed_noise`` (8,) multiplies the model's input noise of the agents of each bin;
    default all 1 (the model as trained).

    ``velocity_noise`` (8, 2): each sample of an agent gets its own velocity offset drawn from
    N(0, std^2 I), std = ``velocity_noise[n - 1, 0]`` [m/s] + ``velocity_noise[n - 1, 1]`` x the
    agent's last observed speed [m/s], added to the model's positions as offset x lead time
    (the form of constant velocity's noise). The model's own noise is one 2-vector per sample
    shared by the whole scene; this term is per agent. Default ``None``: no term and no draw,
    so the random streams stay those of the model alone.

    ``recentre_weight`` (8,) weights in [0, 1]: the sample cloud of an agent is shifted by
    ``recentre_weight[n - 1]`` x (constant-velocity path - the cloud's sample mean) [m] (1: the
    cloud is recentred on the path of the last observed velocity; its shape is kept), before
    the velocity noise is added. Deterministic (no draw); default ``None``, no shift.

    ``speed_ref`` [m/s]: an agent whose last observed speed v exceeds it is forecast at the
    speed the model knows: its observed displacements are divided by c = v / ``speed_ref``, the
    whole forecast above (model, recentring, velocity noise) is made for that slower history,
    and the sample displacements from its current position are multiplied by c. Agents at or
    below it are untouched. Default ``None``: no rescaling.

    ``crowd_speed_ref`` [m/s]: an agent observed for one frame has no speed of its own; it is
    assumed to walk like its crowd. When the median last observed speed v_c of the agents seen
    for at least two frames in the same call exceeds ``crowd_speed_ref``, the one-frame
    agents' sample displacements from their current positions (after everything above) are
    multiplied by c = v_c / ``crowd_speed_ref``. No draw; default ``None``: nothing changes.
    """

    def __init__(
        self, model: SocialImplicit, *, name: str = "social-implicit",
        observed_noise: object = None, velocity_noise: object = None,
        recentre_weight: object = None, speed_ref: float | None = None,
        crowd_speed_ref: float | None = None,
    ) -> None:
        self.model = model.float().eval()
        self.name = name
        on = np.ones(model.t_obs) if observed_noise is None else np.asarray(
            observed_noise, dtype=np.float64)
        if on.shape != (model.t_obs,) or not np.all(np.isfinite(on)) or np.any(on < 0):
            raise ValueError(f"observed_noise must be {model.t_obs} factors >= 0, got {on}")
        self.observed_noise = on
        self.velocity_noise = (None if velocity_noise is None
                               else velocity_noise_array(velocity_noise, model.t_obs))
        self.recentre_weight = (None if recentre_weight is None
                                else recentre_weight_array(recentre_weight, model.t_obs))
        for key, ref in (("speed_ref", speed_ref), ("crowd_speed_ref", crowd_speed_ref)):
            if ref is not None and not (np.isfinite(ref) and ref > 0):
                raise ValueError(f"{key} must be a speed > 0 [m/s] or None, got {ref}")
        self.speed_ref = None if speed_ref is None else float(speed_ref)
        self.crowd_speed_ref = None if crowd_speed_ref is None else float(crowd_speed_ref)
        self.refresh()

    def refresh(self) -> None:
        """Re-read the model's weights (after training or calibrating it further)."""
        self._sampler = SceneSampler(self.model)
        self._lead = lead_times(self.model.t_pred).astype(np.float32)  # [s]

    @property
    def obs_len(self) -> int:
        return self.model.t_obs

    @property
    def horizon(self) -> int:
        return self.model.t_pred

    def predict(
        self, histories: object, num_samples: int, rng: object = None,
        observed: object = None,
    ) -> np.ndarray:
        """Samples (N, 12, S, 2) [m]; ``observed`` (N,) frames actually observed (1..8, more
        is read as 8) selects each agent's ``observed_noise`` factor (None: full histories)."""
        h, s = self._checked(histories, num_samples)
        return self._sample_scenes(h, np.array([len(h)]), s, [as_generator(rng)], observed)

    def predict_scenes(
        self, histories: object, sizes: object, num_samples: int, rngs: list[object],
        observed: object = None,
    ) -> np.ndarray:
        """Independent scenes in one call: ``histories`` (N, 8, 2) [m] are the agents of
        scene 0, then scene 1, ... (``sizes`` (E,) agents each, summing to N), ``rngs`` one
        generator per scene. Scene ``e``'s samples are :meth:`predict` of its agents with
        ``rngs[e]`` (its noise is drawn from its own generator, in the same order; the scenes
        do not interact), computed in one batched pass. Returns (N, 12, S, 2) float32 [m]."""
        h, s = self._checked(histories, num_samples)
        n = np.asarray(sizes, dtype=np.int64)
        if n.ndim != 1 or len(n) != len(rngs) or (len(n) and n.min() < 0) or n.sum() != len(h):
            raise ValueError(f"sizes must be (E,) counts >= 0 summing to {len(h)} agents, one per "
                             f"generator ({len(rngs)}), got {np.asarray(sizes).tolist()}")
        return self._sample_scenes(h, n, s, [as_generator(r) for r in rngs], observed)

    def _checked(self, histories: object, num_samples: int) -> tuple[np.ndarray, int]:
        """``histories`` as float64 (N, 8, 2) and ``num_samples`` as an int; ``ValueError``
        for a wrong shape, NaN/inf or a bad count."""
        h = np.asarray(histories, dtype=np.float64)
        t_obs = self.model.t_obs
        if h.ndim != 3 or h.shape[1:] != (t_obs, 2):
            raise ValueError(f"histories must have shape (N, {t_obs}, 2), got {h.shape}")
        if not np.isfinite(h).all():
            raise ValueError("histories contain NaN or inf")
        if isinstance(num_samples, bool) or int(num_samples) != num_samples or num_samples < 1:
            raise ValueError(f"num_samples must be a positive integer, got {num_samples!r}")
        return h, int(num_samples)

    def _sample_scenes(
        self, h: np.ndarray, sizes: np.ndarray, s: int, gens: list, observed: object,
    ) -> np.ndarray:
        """The samples of scenes of ``sizes`` agents (checked inputs, one generator each)."""
        t_obs = self.model.t_obs
        scales = self.velocity_noise  # (8, 2) or None (no velocity-noise term, no draw)
        first = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        if len(gens) == 1:  # one scene: its draws as they are
            eps = standard_normal_noise(gens[0], s)[None]
            offsets = None if scales is None else standard_normal_noise(gens[0], s, h.shape[0])
        else:
            eps = np.empty((len(sizes), s, 2), dtype=np.float32)  # one (S, 2) draw per scene
            offsets = None if scales is None else np.empty((h.shape[0], s, 2), dtype=np.float32)
            for e, g in enumerate(gens):  # each scene's draws from its own generator, in order
                eps[e] = standard_normal_noise(g, s)
                if offsets is not None:
                    offsets[first[e]:first[e + 1]] = standard_normal_noise(g, s, int(sizes[e]))
        if h.shape[0] == 0:
            return np.zeros((0, self.model.t_pred, s, 2), dtype=np.float32)
        rel = np.zeros(h.shape, dtype=np.float32)
        np.subtract(h[:, 1:], h[:, :-1], out=rel[:, 1:], casting="same_kind")
        bins = np.full(h.shape[0], t_obs - 1)  # 0-based observed-frame bin of each agent
        if observed is not None:
            obs = np.asarray(observed)
            if obs.shape != (h.shape[0],) or (len(obs) and obs.min() < 1):
                raise ValueError(f"observed must be (N,) counts >= 1, got {obs.shape} {obs}")
            bins = np.minimum(obs, t_obs).astype(np.int64) - 1
        factor = self.observed_noise[bins]  # all 1: the sampler's shared-noise path
        speed = np.sqrt((rel[:, -1] ** 2).sum(-1)) / np.float32(DT)  # (N,) last observed [m/s]
        newcomers, crowd = self._newcomers_by_scene(speed, bins, first)  # the crowd as observed,
        fast, scale = self._fast_agents(speed)  # before the fast agents are slowed below
        if len(fast):  # forecast them at the reference speed: slow the history, and its speed
            rel[fast] /= scale[:, None, None]
            speed[fast] = np.sqrt((rel[fast, -1] ** 2).sum(-1)) / np.float32(DT)
        out = self._sampler.sample(rel, eps, h[:, -1], factor, sizes=sizes)
        lead = self._lead  # [s]
        weights = self.recentre_weight  # (8,) or None (no shift)
        w = None if weights is None else weights[bins].astype(np.float32)  # (N,)
        std = None
        if offsets is not None and scales is not None:
            base, per_speed = scales[bins].T
            std = (base + per_speed * speed).astype(np.float32)  # (N,) [m/s]
        kernels = numba_kernels()
        if w is None and std is None and not len(fast) and not len(newcomers):
            return out  # no correction
        if kernels is not None:  # all corrections in one pass over the samples
            n = h.shape[0]
            none = np.zeros(n, dtype=np.float32)
            is_fast, fast_c = np.zeros(n, dtype=np.bool_), np.ones(n, dtype=np.float32)
            is_fast[fast], fast_c[fast] = True, scale
            is_new, new_c = np.zeros(n, dtype=np.bool_), np.ones(n, dtype=np.float32)
            is_new[newcomers], new_c[newcomers] = True, crowd
            current = h[:, -1].astype(np.float32)
            kernels.corrections(
                out, none if w is None else w, current, rel[:, -1] / np.float32(DT),
                lead, np.zeros((0, s, 2), np.float32) if offsets is None else offsets,
                none if std is None else std, is_fast, fast_c, is_new, new_c, current)
            return out
        if w is not None:
            shifted = np.flatnonzero(w > 0)
            if len(shifted):
                _recentre(out, shifted, w[shifted], h[shifted, -1].astype(np.float32),
                          rel[shifted, -1] / np.float32(DT), lead)
        if offsets is not None and std is not None:
            moved = np.flatnonzero(std > 0)  # agents whose bin has std 0 are left as they are
            if len(moved):
                offset = offsets[moved] * std[moved, None, None]  # (M, S, 2) [m/s]
                out[moved] += offset[:, None] * lead[None, :, None, None]
        for moved, c in ((fast, scale[:, None, None, None]), (newcomers, crowd[:, None, None, None])):
            if len(moved):  # displacements from the current position, scaled
                origin = h[moved, -1].astype(np.float32)[:, None, None, :]
                out[moved] = origin + (out[moved] - origin) * c
        return out

    def _newcomers_by_scene(
        self, speed: np.ndarray, bins: np.ndarray, first: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_newcomers_at_crowd_speed` of every scene (agents ``first[e]:first[e + 1]``):
        all their indices (M,) and each one's factor (M,) float32."""
        if self.crowd_speed_ref is None or not (bins == 0).any():
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float32)
        idx, fac = [], []
        scene = np.searchsorted(first, np.flatnonzero(bins == 0), side="right") - 1
        for e in np.unique(scene):  # only the scenes with newcomers
            a, b = first[e], first[e + 1]
            chosen, c = self._newcomers_at_crowd_speed(speed[a:b], bins[a:b])
            if len(chosen):
                idx.append(chosen + a)
                fac.append(np.full(len(chosen), c, dtype=np.float32))
        if not idx:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float32)
        return np.concatenate(idx), np.concatenate(fac)

    def _newcomers_at_crowd_speed(self, speed: np.ndarray, bins: np.ndarray) -> tuple[np.ndarray, np.float32]:
        """Indices of the one-frame agents to scale to their crowd's speed and the factor
        c = median speed of the agents seen >= 2 frames / ``crowd_speed_ref`` (> 1); none
        without a reference, without such a crowd, or when the crowd is not faster."""
        unchanged = np.zeros(0, dtype=np.int64), np.float32(1.0)
        if self.crowd_speed_ref is None:
            return unchanged
        newcomers = np.flatnonzero(bins == 0)
        moving = bins >= 1  # seen for 2 frames or more: a speed of their own
        if not len(newcomers) or not moving.any():
            return unchanged
        c = np.float32(np.median(speed[moving]) / self.crowd_speed_ref)
        return (newcomers, c) if c > 1 else unchanged

    def _fast_agents(self, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Indices of the agents whose last observed ``speed`` (N,) [m/s] exceeds ``speed_ref``
        and their factors c = speed / ``speed_ref`` (> 1, float32); empty without a reference."""
        if self.speed_ref is None:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.float32)
        fast = np.flatnonzero(speed > self.speed_ref)
        return fast, (speed[fast] / np.float32(self.speed_ref)).astype(np.float32)

    __call__ = predict


def _recentre(out: np.ndarray, idx: np.ndarray, w: np.ndarray, last: np.ndarray,
              vel: np.ndarray, lead: np.ndarray) -> None:
    """In place: agents ``idx`` (M,) of the samples ``out`` (N, T, S, 2) [m] move by ``w`` (M,)
    x (constant-velocity path - sample mean); the path is ``last`` (M, 2) [m] + ``vel`` (M, 2)
    [m/s] x ``lead`` (T,) [s]. The numba kernel when available (``SceneSampler``'s switch),
    else numpy; both give the same float32 values."""
    kernels = numba_kernels()
    if kernels is not None:
        kernels.recentre(out, np.asarray(idx, dtype=np.int64), w, last, vel, lead)
        return
    cv = last[:, None, :] + vel[:, None, :] * lead[None, :, None]
    gap = cv - out[idx].mean(axis=2)  # (M, T, 2) [m]
    out[idx] += w[:, None, None, None] * gap[:, :, None, :]


def as_generator(rng: object) -> np.random.Generator | torch.Generator:
    """``rng`` as a generator: numpy and torch Generators unchanged, an int seed or ``None``
    (fresh entropy) as ``numpy.random.default_rng(rng)``."""
    if isinstance(rng, (np.random.Generator, torch.Generator)):
        return rng
    if rng is None or (isinstance(rng, (int, np.integer)) and not isinstance(rng, bool)):
        return np.random.default_rng(rng)
    raise ValueError(
        f"rng must be a numpy.random.Generator, torch.Generator, int seed or None, got {type(rng)}"
    )


def standard_normal_noise(rng: object, num_samples: int, num_agents: int | None = None) -> np.ndarray:
    """float32 standard-normal noise from ``rng`` (see :func:`as_generator`): (S, 2), one
    2-vector per sample, or (N, S, 2) with ``num_agents``."""
    shape = (num_samples, 2) if num_agents is None else (num_agents, num_samples, 2)
    g = as_generator(rng)
    if isinstance(g, torch.Generator):
        return torch.randn(*shape, generator=g, dtype=torch.float32).numpy()
    return g.standard_normal(shape, dtype=np.float32)


def velocity_noise_array(scales: object, t_obs: int) -> np.ndarray:
    """``scales`` as (t_obs, 2) float64 velocity-noise scales per observed-frame bin (base
    [m/s], per unit of speed [1]); ``ValueError`` unless finite and >= 0."""
    d = np.asarray(scales, dtype=np.float64)
    if d.shape != (t_obs, 2) or not np.all(np.isfinite(d)) or np.any(d < 0):
        raise ValueError(
            f"velocity_noise must be ({t_obs}, 2) scales >= 0 (base [m/s], per speed), got {d}")
    return d


def recentre_weight_array(weights: object, t_obs: int) -> np.ndarray:
    """``weights`` as (t_obs,) float64 recentring weights per observed-frame bin; ``ValueError``
    unless finite and in [0, 1]."""
    a = np.asarray(weights, dtype=np.float64)
    if a.shape != (t_obs,) or not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 1):
        raise ValueError(f"recentre_weight must be {t_obs} weights in [0, 1], got {a}")
    return a


def predict_samples(
    model: SocialImplicit, histories: object, num_samples: int, rng: object = None
) -> np.ndarray:
    """Functional form of :meth:`Forecaster.predict` (snapshots the weights on every call: keep a
    :class:`Forecaster` for repeated calls)."""
    return Forecaster(model).predict(histories, num_samples, rng)


#: the folder of the shipped weights files ``<split>.pt``
WEIGHTS_DIR = Path(__file__).with_name("weights")


def load_official(split: str, *, zones: ZoneMode = "reference") -> Forecaster:
    """The authors' released checkpoint for ``split`` (float64 file, run in float32).

    ``zones="reference"`` (default) is what these weights need: cells 1-3 were never trained.
    """
    model = SocialImplicit(noise_sigmas_for(split), zones=zones)
    sd = torch.load(official_checkpoint_path(split), map_location="cpu", weights_only=True)
    model.load_state_dict(sd)
    return Forecaster(model, name=f"official-{split}")


def load_pretrained(split: str, *, path: object = None) -> Forecaster:
    """Our weights trained with ``split`` held out (``predictor/weights/<split>.pt``)."""
    p = Path(path) if path is not None else WEIGHTS_DIR / f"{split}.pt"
    if not p.is_file():
        raise FileNotFoundError(
            f"no trained weights at {p}; `bash scripts/rebuild_weights.sh {split}` builds them "
            f"(predictor/weights/README.md)"
        )
    ck = torch.load(p, map_location="cpu", weights_only=True)
    cfg = json.loads(ck["config"])
    model = SocialImplicit(tuple(cfg["noise_sigmas"]), zones=cfg["zones"])
    model.load_state_dict(ck["state_dict"])
    meta = corrections_of(json.loads(ck.get("meta", "{}")))
    return Forecaster(model, name=f"ours-{split}", **meta)


def load_model_alone(split: str, *, path: object = None) -> Forecaster:
    """Our weights for ``split`` (:func:`load_pretrained`) without their corrections: the model
    as trained, to tell what the model and what the calibration contribute (the plug-in
    ``social_implicit_model``)."""
    shipped = load_pretrained(split, path=path)
    return Forecaster(shipped.model, name=f"ours-model-{split}")


#: the meta keys of the corrections (the :class:`Forecaster` arguments of the same names)
CORRECTION_KEYS = ("observed_noise", "velocity_noise", "recentre_weight", "speed_ref",
                   "crowd_speed_ref")
#: earlier names of meta keys, still read from older weights files (policy folders' copies)
LEGACY_META_KEYS = {"observed_drift": "velocity_noise", "observed_anchor": "recentre_weight"}


def corrections_of(meta: dict) -> dict:
    """The :data:`CORRECTION_KEYS` of a weights file's ``meta`` (None where absent), the keys
    of :data:`LEGACY_META_KEYS` read under their current names; ``ValueError`` if a file has
    one correction under both names."""
    out = {k: meta.get(k) for k in CORRECTION_KEYS}
    for old, new in LEGACY_META_KEYS.items():
        if old in meta:
            if new in meta:
                raise ValueError(f"weights meta has both {old!r} and {new!r}")
            out[new] = meta[old]
    return out
