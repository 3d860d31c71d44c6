"""The channel-calibration file of ``mmphase calibrate``: its writer, its readers, and the
phase estimator's options it gives.

The file (JSON)::

    {"format": "mmphase-calibration", "version": 1,
     "channels": [{"tx": 0, "rx": 0, "phase_deg": 0.0, "gain": 1.0}, ...], ...}

``phase_deg`` and ``gain`` describe the board (``measured = true * gain * exp(i phase)``);
the estimator multiplies by the inverse. The fit itself is
:func:`mmphase.velocity.calibration.calibrate_capture`.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.errors import ConfigError
from mmphase.files import atomic_path
from mmphase.files.reading import MAX_CONFIG_BYTES, read_bounded_text
from mmphase.radar.config import RadarConfig

__all__ = [
    "FORMAT",
    "calibration_channels",
    "calibration_options",
    "load_angle_sigma",
    "load_calibration",
    "read_truth_velocity",
    "save_calibration",
]

FORMAT = "mmphase-calibration"
"""The ``format`` field of a calibration file."""


def save_calibration(
    path: str | os.PathLike[str],
    factors: np.ndarray,
    config: RadarConfig,
    extra: dict[str, Any] | None = None,
) -> None:
    """Write the factors (``config.tx_indices`` x ``config.rx_indices`` order) as JSON,
    atomically (``PATH.tmp`` renamed); a factor that is not finite raises ConfigError
    (nothing written)."""
    g = np.asarray(factors, dtype=np.complex128).reshape(-1)
    if not np.all(np.isfinite(g)):
        k = int(np.argmin(np.isfinite(g)))
        raise ConfigError(
            f"{path}: the calibration factor of channel {k} is {g[k]}, not finite; not written"
        )
    chans = []
    i = 0
    for t in config.tx_indices:
        for rx in config.rx_indices:
            chans.append(
                {
                    "tx": int(t),
                    "rx": int(rx),
                    "phase_deg": round(float(np.degrees(np.angle(g[i]))), 6),
                    "gain": round(float(abs(g[i])), 6),
                }
            )
            i += 1
    doc = {"format": FORMAT, "version": 1, "channels": chans, **(extra or {})}
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def calibration_channels(path: str | os.PathLike[str]) -> dict[tuple[int, int], complex]:
    """The complex gain of every ``(tx, rx)`` channel of a calibration file (no config
    needed: the check of ``batch --calibration`` before any run is read).

    Raises
    ------
    ConfigError
        Not a calibration file, or bad values.
    """
    path = Path(path)
    try:
        doc = json.loads(read_bounded_text(path, "calibration file", MAX_CONFIG_BYTES, ConfigError))
    except FileNotFoundError:
        raise ConfigError(f"{path}: calibration file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a calibration JSON file ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ConfigError(f"{path}: not an mmphase calibration file (format {FORMAT!r})")
    table: dict[tuple[int, int], complex] = {}
    for ch in _channels(doc, path):
        table[(ch[0], ch[1])] = ch[2]
    return table


def load_calibration(path: str | os.PathLike[str], config: RadarConfig) -> np.ndarray:
    """The estimator's correction (``1 / g`` per virtual channel, ``config`` order).

    Raises
    ------
    ConfigError
        Not a calibration file, bad values, or a channel of the config missing.
    """
    path = Path(path)
    table = calibration_channels(path)
    out = []
    for t in config.tx_indices:
        for rx in config.rx_indices:
            if (t, rx) not in table:
                raise ConfigError(f"{path}: no calibration of TX{t} RX{rx}, which the config uses")
            out.append(1.0 / table[(t, rx)])
    return np.asarray(out, dtype=np.complex128)


def load_angle_sigma(path: str | os.PathLike[str], key: str = "angle_sigma_deg") -> float:
    """The calibration's residual azimuth uncertainty (``angle_sigma_deg``; or
    ``elevation_sigma_deg`` as ``key``) in radians; 0 when the file does not give it
    (older files, TI's compensation).

    Raises
    ------
    ConfigError
        Not readable JSON, or a value that is not a finite number >= 0.
    """
    path = Path(path)
    try:
        doc = json.loads(read_bounded_text(path, "calibration file", MAX_CONFIG_BYTES, ConfigError))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"{path}: not a calibration JSON file ({exc})") from None
    value = doc.get(key) if isinstance(doc, dict) else None
    if value is None:
        return 0.0
    try:
        sigma = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: {key} must be a number") from None
    if not (math.isfinite(sigma) and sigma >= 0):
        raise ConfigError(f"{path}: {key} must be finite and >= 0, got {sigma}")
    return math.radians(sigma)


def _channels(doc: dict, path: Path) -> Iterable[tuple[int, int, complex]]:
    chans = doc.get("channels")
    if not isinstance(chans, list) or not chans:
        raise ConfigError(f"{path}: no channels")
    for ch in chans:
        try:
            t, rx = int(ch["tx"]), int(ch["rx"])
            ph, gain = float(ch["phase_deg"]), float(ch["gain"])
        except (KeyError, TypeError, ValueError):
            raise ConfigError(f"{path}: a channel needs tx, rx, phase_deg and gain") from None
        if not (math.isfinite(ph) and math.isfinite(gain) and gain > 0):
            raise ConfigError(f"{path}: TX{t} RX{rx}: phase and a positive gain needed")
        yield t, rx, gain * complex(math.cos(math.radians(ph)), math.sin(math.radians(ph)))


def read_truth_velocity(path: str | os.PathLike[str]) -> dict[int, np.ndarray]:
    """Per-frame radar velocity ``(vx, vy)`` of a truth table (``frame`` and
    ``velocity_x_mps`` or ``velocity_mps``, and ``velocity_y_mps`` when present, else 0)."""
    from mmphase.io.tables import read_estimates

    t = read_estimates(path)
    names = t.dtype.names or ()
    vx = t["velocity_x_mps"] if "velocity_x_mps" in names else t["velocity_mps"]
    vy = t["velocity_y_mps"] if "velocity_y_mps" in names else np.zeros(len(t))
    return {
        int(f): np.array([x, y])
        for f, x, y in zip(t["frame"], vx, vy, strict=True)
        if math.isfinite(x) and math.isfinite(y)
    }


def calibration_options(
    path: str | os.PathLike[str] | None, config: RadarConfig, motion: str = "forward"
) -> dict[str, Any]:
    """Phase-estimator keyword arguments of a channel calibration, as ``estimate`` applies it.

    Parameters
    ----------
    path : path-like or None
        A ``mmphase calibrate`` JSON; None: the config's ``compRangeBiasAndRxChanPhase``
        when it has one.
    config : RadarConfig
    motion : {"forward", "planar", "3d"}
        A vector motion also takes the file's residual angle uncertainty.

    Returns
    -------
    dict
        ``channel_calibration`` (complex per-channel correction, shape ``(n_tx * n_rx,)``)
        and, with a file and a vector motion, ``angle_bias_sigma`` and
        ``elevation_bias_sigma`` (rad); empty when there is nothing to apply.

    Raises
    ------
    ConfigError
        Not a calibration file, or a channel of the config missing from it.
    """
    if path is None:
        comp = config.channel_compensation
        return {} if comp is None else {"channel_calibration": comp}
    out: dict[str, Any] = {"channel_calibration": load_calibration(path, config)}
    if motion != "forward":
        out["angle_bias_sigma"] = load_angle_sigma(path)
        out["elevation_bias_sigma"] = load_angle_sigma(path, "elevation_sigma_deg")
    return out
