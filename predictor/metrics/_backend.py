"""Choice between the numba kernels (``_kernels.py``) and the plain numpy implementation.

numba is optional: when it cannot be imported, or when the environment variable
``CROWDENV_METRICS_NO_NUMBA`` is set to anything but "" or "0" at import time, or when
``USE_NUMBA`` is set to False (tests do), the numpy implementation is used. Both give the same
results up to rounding (see ``docs/metrics.md``). The kernels are imported on first use, so
importing ``predictor.metrics`` does not import numba.
"""

from __future__ import annotations

import os
from types import ModuleType

USE_NUMBA: bool = os.environ.get("CROWDENV_METRICS_NO_NUMBA", "").strip() in ("", "0")

_loaded: list[ModuleType | None] = []  # the kernels module (or None) once an import was tried


def kernels() -> ModuleType | None:
    """The numba kernels module, or None if numba is disabled or not importable."""
    if not USE_NUMBA:
        return None
    if not _loaded:
        try:
            from . import _kernels
        except ImportError:  # numba (or llvmlite) missing
            _loaded.append(None)
        else:
            _loaded.append(_kernels)
    return _loaded[0]
