"""Per-frame velocity of a recording with a trained model: the ``estimate --method learned`` rows.

The rows have the columns of every estimator
(``frame,time_s,velocity_mps,velocity_std_mps,n_reflectors,status``): no standard
deviation and no reflector count (the network has neither), status ``ok`` (with an IMU
log) or ``ok-radar-only`` (without). A model trained with lateral truth (its card's
``data.has_vy``) also gives the planar columns of ``estimate --motion planar``:
``velocity_y_mps`` (REP 103, left positive), with ``velocity_y_std_mps``, ``yaw_rate_rps``
and ``yaw_rate_std_rps`` empty (no uncertainty, no yaw-rate output). The GRU runs causally
from the first frame asked for.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from mmphase.learned import DEFAULT_MODEL

__all__ = ["estimate_learned", "model_motion"]


def model_motion(card: dict) -> str:
    """``"planar"`` when a model card says the model was trained with lateral truth (``v_y``
    is then an output worth reporting), else ``"forward"``."""
    data = card.get("data", {}) if isinstance(card, dict) else {}
    return "planar" if data.get("has_vy") else "forward"


def estimate_learned(
    capture,
    config,
    *,
    imu=None,
    model_path: str | Path | None = None,
    start: int = 0,
    stop: int | None = None,
    progress: bool = False,
) -> tuple[list[dict], dict]:
    """Velocity of frames ``start .. stop - 1`` of ``capture`` with a learned model.

    Parameters
    ----------
    capture : Capture
    config : RadarConfig
    imu : ImuLog, optional
        The IMU log on the radar clock; without it the model runs radar-only.
    model_path : path, optional
        A model written by ``mmphase learned train`` (default: the shipped model).
    start, stop : int
    progress : bool
        A progress bar over the heatmaps on stderr.

    Returns
    -------
    rows : list of dict
        One estimate-table row per frame (with the planar keys when ``info["motion"]`` is
        ``"planar"``).
    info : dict
        ``model`` (path), ``motion`` (:func:`model_motion` of its card),
        ``heatmap_ms_per_frame``, ``network_ms_per_frame`` (after the one-off compilation),
        ``compile_s``.
    """
    import jax.numpy as jnp

    from mmphase.learned.data import run_inputs
    from mmphase.learned.model import load_model
    from mmphase.learned.train import predict_jax

    path = Path(model_path) if model_path is not None else DEFAULT_MODEL
    model, card = load_model(path)
    motion = model_motion(card)
    spec = model.spec
    t0 = time.perf_counter()
    radar, aux = run_inputs(capture, config, spec, imu, start=start, stop=stop, progress=progress)
    t1 = time.perf_counter()
    n = radar.shape[0]
    r, a = jnp.asarray(radar), jnp.asarray(aux)
    pred = np.asarray(predict_jax(model, r, a))  # first call compiles
    t2 = time.perf_counter()
    pred = np.asarray(predict_jax(model, r, a).block_until_ready())
    t3 = time.perf_counter()
    status = "ok" if imu is not None else "ok-radar-only"
    rows = [
        {
            "frame": start + k,
            "time_s": (start + k) * config.frame_period_s,
            "velocity_mps": float(pred[k, 0]),
            "velocity_std_mps": math.nan,
            "n_reflectors": None,
            "status": status,
        }
        for k in range(n)
    ]
    if motion == "planar":
        for k, row in enumerate(rows):
            row.update(
                velocity_y_mps=float(pred[k, 1]),
                velocity_y_std_mps=math.nan,
                yaw_rate_rps=math.nan,
                yaw_rate_std_rps=math.nan,
            )
    info = {
        "model": str(path),
        "motion": motion,
        "heatmap_ms_per_frame": 1e3 * (t1 - t0) / max(n, 1),
        "network_ms_per_frame": 1e3 * (t3 - t2) / max(n, 1),
        "compile_s": max(0.0, (t2 - t1) - (t3 - t2)),
    }
    return rows, info
