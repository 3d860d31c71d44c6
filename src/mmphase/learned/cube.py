"""Range-Doppler-azimuth cubes from raw ADC frames, on one fixed grid for every waveform.

The input of the ``learned`` velocity network (:mod:`mmphase.learned.velnet`). Per frame,
from the cube ``(loop, tx, rx, sample)``:

1. **Range FFT** (Hann window, chirp mean removed: the ADC DC offset) at the waveform's
   own bins; only bins between :attr:`CubeGrid.min_range_m` (antenna leakage excluded) and
   :attr:`CubeGrid.max_range_m` are kept.
2. **Doppler on a velocity grid**: the slow-time DFT (Hann window over every loop of the
   frame) is evaluated at the Doppler frequencies of a fixed grid of radial velocities
   ``v_r`` (:attr:`CubeGrid.velocity_mps`; ``f = 2 v_r T_r / lambda`` cycles per loop,
   ``T_r`` the same-TX repeat period), so every waveform lands on the same velocity axis
   (band-limited interpolation; beyond the waveform's unambiguous speed the spectrum
   aliases, as it does for the Doppler baseline). Positive ``v_r`` is receding, so a
   static reflector ahead of a radar driving forward at ``v`` is at ``v_r = -v cos(az)``.
3. **TDM compensation**: the chirp of slot ``s`` of a loop of ``C`` chirps is ``s / C`` of
   ``T_r`` late, so it carries an extra ``2 pi f s / C``; removed exactly per grid velocity.
4. **Azimuth**: a Bartlett beam over the board's virtual array (elevation taken as zero)
   on :attr:`CubeGrid.azimuth_deg`, REP 103 (positive to the left).
5. **Range bands**: the power is summed over the range bins of each band
   (:attr:`CubeGrid.range_edges_m`), then ``10 log10``.

:func:`normalise_cube` scales a cube to ``[0, 1]`` over :attr:`CubeGrid.dynamic_range_db`
below its peak (the absolute level - RX gain, ADC scale, transmit power - is removed).

Examples
--------
>>> import numpy as np
>>> from mmphase.sim import make_scenario, reflectors_at, synthesize_frames
>>> s = make_scenario("demo", reflectors_at([4.0], azimuths_deg=[0.0]), speed=1.0, frames=1)
>>> grid = CubeGrid()
>>> db = range_doppler_azimuth(next(synthesize_frames(s, 1, seed=0)), s.config, grid)
>>> b, d, a = np.unravel_index(np.argmax(db), db.shape)
>>> round(float(grid.velocity_mps[d]), 2)  # the reflector approaches at 1 m/s
-1.0
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass

import numpy as np

from mmphase.errors import ConfigError
from mmphase.learned.heatmap import azimuth_steering, checked_frame, tdm_phases
from mmphase.radar.config import RadarConfig
from mmphase.velocity.dsp import window

__all__ = ["CubeGrid", "normalise_cube", "range_doppler_azimuth"]


@dataclass(frozen=True)
class CubeGrid:
    """The fixed range-band x velocity x azimuth grid every waveform is mapped to.

    Parameters
    ----------
    range_edges_m : tuple of float
        Edges of the range bands, m (increasing; the first is the leakage cut).
    n_velocity : int
        Radial-velocity cells, uniform over ``[-max_velocity_mps, max_velocity_mps)``.
    max_velocity_mps : float
        Edge of the velocity axis, m/s.
    n_azimuth : int
        Azimuth cells over ``[-max_azimuth_deg, max_azimuth_deg]`` (cell centres).
    max_azimuth_deg : float
        Edge of the azimuth field, degrees (REP 103: positive left).
    dynamic_range_db : float
        dB below the peak that :func:`normalise_cube` maps to 0.
    """

    range_edges_m: tuple[float, ...] = (0.3, 1.5, 3.0, 5.0, 7.5, 10.0, 13.0, 17.0, 22.0, 28.0)
    n_velocity: int = 128
    max_velocity_mps: float = 3.2
    n_azimuth: int = 16
    max_azimuth_deg: float = 64.0
    dynamic_range_db: float = 40.0

    def __post_init__(self) -> None:
        e = np.asarray(self.range_edges_m, dtype=float)
        if e.size < 2 or not np.all(np.diff(e) > 0) or e[0] < 0:
            raise ConfigError(f"cube grid: range_edges_m must increase from >= 0, got {e}")
        for name in ("n_velocity", "n_azimuth"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or v < 2:
                raise ConfigError(f"cube grid: {name} must be an integer >= 2, got {v}")
        if not (np.isfinite(self.max_velocity_mps) and self.max_velocity_mps > 0):
            raise ConfigError(
                f"cube grid: max_velocity_mps must be > 0, got {self.max_velocity_mps}"
            )
        if not (np.isfinite(self.max_azimuth_deg) and 0 < self.max_azimuth_deg <= 90):
            raise ConfigError(
                f"cube grid: max_azimuth_deg must be in (0, 90], got {self.max_azimuth_deg}"
            )
        if not (np.isfinite(self.dynamic_range_db) and self.dynamic_range_db > 0):
            raise ConfigError(
                f"cube grid: dynamic_range_db must be > 0, got {self.dynamic_range_db}"
            )

    @property
    def n_bands(self) -> int:
        """Number of range bands."""
        return len(self.range_edges_m) - 1

    @property
    def velocity_mps(self) -> np.ndarray:
        """Cell radial velocities, m/s (positive receding), shape ``(n_velocity,)``."""
        step = 2 * self.max_velocity_mps / self.n_velocity
        return -self.max_velocity_mps + step * np.arange(self.n_velocity)

    @property
    def azimuth_deg(self) -> np.ndarray:
        """Cell-centre azimuths, degrees, positive left (REP 103), shape ``(n_azimuth,)``."""
        edge = self.max_azimuth_deg
        step = 2 * edge / self.n_azimuth
        return -edge + step * (np.arange(self.n_azimuth) + 0.5)

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(n_bands, n_velocity, n_azimuth)``."""
        return (self.n_bands, self.n_velocity, self.n_azimuth)

    def to_dict(self) -> dict:
        """The parameters as a JSON-ready mapping."""
        d = asdict(self)
        d["range_edges_m"] = [float(x) for x in self.range_edges_m]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> CubeGrid:
        d = dict(d)
        d["range_edges_m"] = tuple(float(x) for x in d["range_edges_m"])
        return cls(**d)


@functools.lru_cache(maxsize=8)
def _operators(config: RadarConfig, grid: CubeGrid):
    """Range window, kept bins and band of each, Doppler DFT x TDM table, steering."""
    n_s = config.num_samples
    rwin = window(n_s, "hann").astype(np.float32)
    rng = np.arange(n_s) * config.range_resolution_m
    edges = np.asarray(grid.range_edges_m)
    band = np.searchsorted(edges, rng, side="right") - 1
    keep = np.flatnonzero((band >= 0) & (band < grid.n_bands) & (rng <= 0.95 * config.max_range_m))
    n_l = config.loops_per_frame
    f = 2 * grid.velocity_mps * config.chirp_repeat_s / config.wavelength_m  # cycles per loop
    dwin = window(n_l, "hann") if n_l > 1 else np.ones(1)
    dwin = dwin / dwin.sum()
    dft = np.exp(-2j * np.pi * np.multiply.outer(f, np.arange(n_l))) * dwin  # (V, L)
    tdm = tdm_phases(config, f)  # (V, T)
    steer = azimuth_steering(config, grid.azimuth_deg)  # (C, A)
    onehot = np.zeros((keep.size, grid.n_bands), np.float32)
    onehot[np.arange(keep.size), band[keep]] = 1.0
    return (
        rwin,
        keep,
        dft.astype(np.complex64),
        tdm.astype(np.complex64),
        steer.astype(np.complex64),
        onehot,
    )


def range_doppler_azimuth(
    cube: np.ndarray, config: RadarConfig, grid: CubeGrid | None = None
) -> np.ndarray:
    """The range-band x radial-velocity x azimuth power of one frame, dB.

    Parameters
    ----------
    cube : ndarray of complex, shape ``(loop, tx, rx, sample)``
        One decoded frame (ADC counts).
    config : RadarConfig
    grid : CubeGrid, optional

    Returns
    -------
    ndarray of float32, shape ``(n_bands, n_velocity, n_azimuth)``
        ``10 log10`` of the summed power per band (bands the waveform cannot reach hold
        the cube's minimum).
    """
    grid = CubeGrid() if grid is None else grid
    x = checked_frame(cube, config, "cube: frame shape")
    rwin, keep, dft, tdm, steer, onehot = _operators(config, grid)
    n_l, n_tx, n_rx, _n_s = x.shape
    z0 = x.astype(np.complex64)
    z0 = z0 - z0.mean(axis=-1, keepdims=True)
    z = np.fft.fft(z0 * rwin, axis=-1)[..., keep].astype(np.complex64)  # (L, T, R, K)
    z = (dft @ z.reshape(n_l, -1)).reshape(-1, n_tx, n_rx, keep.size)  # (V, T, R, K)
    z *= tdm[:, :, None, None]
    z = z.reshape(z.shape[0], n_tx * n_rx, keep.size)
    beam = np.einsum("vck,ca->vka", z, steer, optimize=True)  # (V, K, A)
    power = beam.real**2 + beam.imag**2
    banded = np.einsum("vka,kb->bva", power, onehot, optimize=True)  # (B, V, A)
    db = (10.0 * np.log10(banded + 1e-9)).astype(np.float32)
    empty = onehot.sum(axis=0) == 0
    if empty.any():
        db[empty] = db[~empty].min() if (~empty).any() else np.float32(-90.0)
    return db


def normalise_cube(db: np.ndarray, dynamic_range_db: float = 40.0) -> np.ndarray:
    """Scale dB cubes to ``[0, 1]``: 1 at each cube's peak, 0 at ``dynamic_range_db`` below.

    Parameters
    ----------
    db : ndarray, shape ``(..., n_bands, n_velocity, n_azimuth)``

    Returns
    -------
    ndarray of float32, same shape
    """
    d = np.asarray(db, dtype=np.float32)
    peak = d.max(axis=(-3, -2, -1), keepdims=True)
    return np.clip((d - peak) / dynamic_range_db + 1.0, 0.0, 1.0).astype(np.float32)
