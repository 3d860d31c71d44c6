"""Velocity-network samples of a campaign: normalised cubes and truth, cached (numpy).

A run directory (as ``mmphase simulate DIR`` writes it) holds ``radar.cfg``,
``groundtruth.csv`` and ``adc_data.bin``. Its cubes (:mod:`mmphase.learned.cube`) are
computed once and cached as float16 ``(frame, band, velocity, azimuth)`` in ``[0, 1]``,
written atomically, in one of two places (:func:`cache_file`):

- a **cache directory** (``mmphase learned train --cache DIR``, by default a temporary
  one): ``<run name>-<hash of the run's path>-cube-<key>.npz``. A training never writes
  into its input campaign;
- **inside the run**, ``cube-<key>.npz``, only where the run's own writer put it: the large
  training campaigns of ``benchmarks/learned_campaign.py wide`` cache each run's cubes as
  part of the run and delete its ADC file (under 1 MB a run instead of tens of MB).
  Such a cache is read (never written) by a training.

``key``: a hash of the :class:`~mmphase.learned.cube.CubeGrid`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mmphase.errors import MmphaseError
from mmphase.files import atomic_path
from mmphase.learned.cube import CubeGrid, normalise_cube, range_doppler_azimuth
from mmphase.learned.data import cache_location, find_runs, read_groundtruth

__all__ = [
    "CubeRun",
    "cache_file",
    "cache_path",
    "capture_cubes",
    "find_cube_runs",
    "load_cube_run",
]


@dataclass(eq=False)
class CubeRun:
    """One run as velocity-network samples.

    Attributes
    ----------
    name : str
    cubes : ndarray of float16, shape ``(frame, band, velocity, azimuth)``
    vx : ndarray of float32, shape ``(frame,)``, m/s
    vy : ndarray of float32, shape ``(frame,)``, or None (no lateral truth), m/s
    info : dict
        ``scenario``, ``family`` and a few waveform numbers (for the model card).
    """

    name: str
    cubes: np.ndarray = field(repr=False)
    vx: np.ndarray = field(repr=False)
    vy: np.ndarray | None = field(repr=False)
    info: dict = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.vx.size)


def grid_key(grid: CubeGrid) -> str:
    """Short hash of a grid's parameters (the cache file's name)."""
    text = json.dumps(grid.to_dict(), sort_keys=True)
    return hashlib.sha1(text.encode()).hexdigest()[:10]


def cache_path(run_dir: Path, grid: CubeGrid) -> Path:
    """The in-run cache of ``run_dir`` on ``grid`` (written only by the run's own writer)."""
    return Path(run_dir) / f"cube-{grid_key(grid)}.npz"


def cache_file(run_dir: Path, grid: CubeGrid, cache_dir: Path | None) -> Path:
    """Where the cubes of ``run_dir`` on ``grid`` are cached: in ``cache_dir``, or in the
    run (:func:`cache_path`) when ``cache_dir`` is None
    (:func:`~mmphase.learned.data.cache_location`)."""
    return cache_location(run_dir, cache_path(run_dir, grid).name, cache_dir)


def capture_cubes(
    capture, config, grid: CubeGrid, *, start: int = 0, stop: int | None = None, progress=False
) -> np.ndarray:
    """Normalised cubes of frames ``start .. stop - 1``: float32 ``(frame, B, V, A)``."""
    stop = len(capture) if stop is None else min(stop, len(capture))
    frames = range(start, stop)
    if progress:
        import sys

        from tqdm import tqdm

        frames = tqdm(frames, desc="cubes", unit="frame", file=sys.stderr, disable=None)
    out = np.zeros((len(range(start, stop)), *grid.shape), np.float32)
    for k, i in enumerate(frames):
        out[k] = normalise_cube(
            range_doppler_azimuth(capture.frame(i), config, grid), grid.dynamic_range_db
        )
    return out


def _run_info(run_dir: Path, config) -> dict:
    info: dict = {
        "scenario": "unknown",
        "family": "unknown",
        "n_tx": config.n_tx,
        "num_samples": config.num_samples,
        "loops_per_frame": config.loops_per_frame,
        "board": config.board,
    }
    meta = run_dir / "simulation.json"
    if meta.is_file():
        with contextlib.suppress(OSError, ValueError):
            m = json.loads(meta.read_text(encoding="utf-8"))
            info["scenario"] = str(m.get("scenario", "unknown"))
    name = info["scenario"]
    info["family"] = name.split(":")[0] if ":" in name else name.rsplit("-", 1)[0]
    return info


def _read_cache(path: Path) -> np.ndarray:
    try:
        with np.load(path, allow_pickle=False) as z:
            return z["cubes"]
    except (OSError, ValueError, KeyError) as exc:
        raise MmphaseError(f"{path}: cannot read the cube cache ({exc}); delete it") from None


def load_cube_run(
    run_dir: str | Path,
    grid: CubeGrid,
    *,
    cache_dir: str | Path | None = None,
    write_cache: bool = False,
) -> CubeRun:
    """A run as :class:`CubeRun`.

    The cubes come from ``cache_dir``'s cache of the run when there is one, else from the
    run's own cache (:func:`cache_path`, read only), else from its ADC - and are then
    written to :func:`cache_file` of ``cache_dir`` when ``write_cache`` (with ``cache_dir``
    None: into the run, for a campaign writer caching its own runs).
    """
    from mmphase.radar.load import load_config
    from mmphase.sim.recording import recorded_board

    d = Path(run_dir)
    config = load_config(d / "radar.cfg", board=recorded_board(d))
    vx, vy = read_groundtruth(d / "groundtruth.csv")
    target = cache_file(d, grid, None if cache_dir is None else Path(cache_dir))
    info = _run_info(d, config)
    cubes = None
    for cache in dict.fromkeys((target, cache_path(d, grid))):
        if cache.is_file():
            cubes = _read_cache(cache)
            break
    if cubes is None:
        from mmphase.radar.capture import open_capture

        if not (d / "adc_data.bin").is_file():
            raise MmphaseError(f"{d}: no adc_data.bin and no {cache_path(d, grid).name}")
        with open_capture(d / "adc_data.bin", config) as capture:
            n = min(len(capture), vx.size)
            cubes = capture_cubes(capture, config, grid, stop=n).astype(np.float16)
        if write_cache:
            with atomic_path(target, ".tmp.npz") as tmp:
                np.savez(tmp, cubes=cubes)
    n = min(cubes.shape[0], vx.size)
    return CubeRun(
        name=d.name,
        cubes=cubes[:n],
        vx=vx[:n].astype(np.float32),
        vy=None if vy is None else vy[:n].astype(np.float32),
        info=info,
    )


def find_cube_runs(
    campaign: str | Path, grid: CubeGrid, cache_dir: str | Path | None = None
) -> list[Path]:
    """Run directories of a campaign (sorted): ``radar.cfg``, ``groundtruth.csv`` and either
    ``adc_data.bin`` or a cube cache of ``grid`` (the run's own, or ``cache_dir``'s).

    Raises
    ------
    MmphaseError
        Not a directory, or no run in it.
    """

    def caches(d: Path) -> list[Path]:
        mine = [cache_path(d, grid)]
        return mine if cache_dir is None else [*mine, cache_file(d, grid, Path(cache_dir))]

    return find_runs(campaign, ("radar.cfg", "groundtruth.csv"), caches)
