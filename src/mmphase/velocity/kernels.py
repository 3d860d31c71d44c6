"""Which implementation runs the per-reflector slow-time stages: numba or numpy.

The numpy functions of :mod:`mmphase.velocity.dsp` are the reference; with numba
installed (``pip install 'mmphase[fast]'``) the per-reflector stages (the phase-slope
fit, the first phase step, the angle search of a two-level array, the origin
correction), the consensus weights, the forward consensus, the vector models' robust
fit, error terms and direction splitter, and the small front-end steps around the FFTs
and products run as compiled kernels (:mod:`mmphase.velocity.compiled`) that give the
same values to about 1e-13 (other summation orders). The environment variable
``MMPHASE_KERNELS`` chooses:

- unset, empty or ``default``: numba only where it pays: when the process said it is
  about to estimate a long run (:func:`expect_frames`, called by ``mmphase estimate``,
  a ``mmphase batch`` task and ``mmphase stream``: at least
  :data:`LONG_RUN_FRAMES` frames, or an open-ended live stream), numba is installed and
  its on-disk cache of the kernels is warm (compiled before: compiling them costs
  15-60 s of CPU once, loading them about 0.7-1.2 s a process); the numpy path otherwise;
- ``numpy``: never numba;
- ``auto``: numba whenever it imports (compiling the kernels the first time);
- ``numba``: numba, an error when it is missing.

The choice is made once a process, when the first phase estimator is made (numba is not
imported before: commands that estimate nothing, and short runs, do not pay its
import).

>>> backend() in ("numba", "numpy")
True
"""

from __future__ import annotations

import importlib
import importlib.util
import os
from types import ModuleType
from typing import Any

import numpy as np

from mmphase.errors import ConfigError

ENV_VAR = "MMPHASE_KERNELS"
CHOICES = ("auto", "default", "numba", "numpy")

LONG_RUN_FRAMES = 1000
"""Frames from which the default choice takes the numba kernels (when installed and
compiled). Loading them costs about 0.7 s of CPU a process; they save 1.1-1.9 ms a
frame (docs/benchmarks.md, *Compiled kernels*): the break-even is some 400-650 frames,
1000 leaves a margin."""

_state: dict[str, ModuleType | None] = {}
_expected: dict[str, int | None] = {}


def requested() -> str:
    """The value of ``MMPHASE_KERNELS`` (``default`` when unset or empty).

    Raises
    ------
    ConfigError
        For a value outside :data:`CHOICES`.
    """
    mode = os.environ.get(ENV_VAR, "").strip().lower() or "default"
    if mode not in CHOICES:
        raise ConfigError(
            f"{ENV_VAR}={os.environ.get(ENV_VAR)!r}: expected one of auto, default, numba, numpy"
        )
    return mode


def expect_frames(n: int | None) -> None:
    """Say how many frames this process is about to estimate (None: an open-ended live
    stream); call it before the first phase estimator is made. With ``MMPHASE_KERNELS``
    unset, a run of at least :data:`LONG_RUN_FRAMES` frames (or a stream) takes the numba
    kernels when they are installed and compiled."""
    _expected["frames"] = None if n is None else int(n)


def long_run() -> bool:
    """True when :func:`expect_frames` announced a stream or at least
    :data:`LONG_RUN_FRAMES` frames."""
    if "frames" not in _expected:
        return False
    n = _expected["frames"]
    return n is None or n >= LONG_RUN_FRAMES


def compiled() -> ModuleType | None:
    """The module of numba kernels, or None when the numpy path is to run.

    Raises
    ------
    ConfigError
        ``MMPHASE_KERNELS`` is invalid, or is ``numba`` without numba installed.
    """
    if "module" not in _state:
        mode = requested()
        module = None
        if mode == "default":
            module = _warm_kernels() if long_run() else None
        elif mode != "numpy":
            try:
                module = importlib.import_module("mmphase.velocity.compiled")
            except ImportError as exc:
                if mode == "numba":
                    raise ConfigError(
                        f"{ENV_VAR}=numba but numba does not import ({exc}); "
                        "pip install 'mmphase[fast]'"
                    ) from None
        _state["module"] = module
    return _state["module"]


def _warm_kernels() -> ModuleType | None:
    """The kernels when numba is installed and every kernel is in numba's on-disk cache
    for this source and numba version (no compiling); else None."""
    if importlib.util.find_spec("numba") is None:
        return None
    try:
        module = importlib.import_module("mmphase.velocity.compiled")
    except ImportError:
        return None
    return module if cache_is_warm(module) else None


CORE_KERNELS = (
    "profile_spectrum_input",
    "range_doppler_maxima",
    "raw_coefficients",
    "reflector_major",
    "alias_steps",
    "fit_phase_slope",
    "vote_weights",
    "fuse_forward",
)
"""The kernels every phase estimate from raw values calls: compiled once, the cache is
warm (another array or motion model may still compile one of its own, a few seconds
once)."""


def cache_is_warm(module: ModuleType, names: tuple[str, ...] = CORE_KERNELS) -> bool:
    """True when each numba function ``names`` of ``module`` has a fresh entry in numba's
    on-disk cache (an index for this source stamp and numba version). Reads numba's
    cache index (not a public API): anything unexpected counts as cold."""
    for name in names:
        try:
            if not getattr(module, name)._cache._cache_file._load_index():
                return False
        except Exception:  # another numba's internals: treat as not compiled
            return False
    return True


def columns(k: int, *arrays: Any) -> tuple[np.ndarray, ...] | None:
    """``arrays`` as contiguous float64 ``(k,)`` columns for a kernel, which indexes them
    without bounds checks; None when one has another shape (the caller's numpy path then
    broadcasts it, or raises, as it always did)."""
    out = tuple(np.asarray(x, dtype=np.float64) for x in arrays)
    if any(a.shape != (k,) for a in out):
        return None
    return tuple(np.ascontiguousarray(a) for a in out)


def backend() -> str:
    """``"numba"`` or ``"numpy"``: what the kernels of this process run on."""
    return "numpy" if compiled() is None else "numba"


def reset() -> None:
    """Forget the choice and the expected frames (the next kernel call reads
    ``MMPHASE_KERNELS`` again)."""
    _state.clear()
    _expected.clear()
