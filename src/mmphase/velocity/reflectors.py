"""Static-reflector selection: tracks of range peaks across frames.

A static reflector seen from a moving platform drifts in range at its radial velocity
``v_r = -v cos(theta)``. A :class:`ReflectorTracker` keeps one track per reflector,
predicts each track's range in the next frame from the platform's motion (the last fused
ego velocity and the track's direction, or the track's own radial velocity), and matches
the new frame's peaks to the predictions within a gate of a few range bins (``+-3`` by
default). A peak that matches a track seen before is *consistent*; a peak without a
track starts a new one. Each track also remembers how often its velocity agreed with the
fused consensus, so that a walker or a return riding on the platform, once seen
disagreeing, weighs less in later frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Association", "ReflectorTracker", "Track"]


@dataclass
class Track:
    """One reflector followed across frames.

    Attributes
    ----------
    track_id : int
    range_m : float
        Range at the last update, m.
    time_s : float
        Time of the last update, s.
    radial_velocity_mps : float
        Last measured radial velocity, m/s (NaN if unknown).
    cos_boresight : float
        Last cosine of the angle off boresight (NaN if unknown).
    hits : int
        Frames in which the track was matched (including its first).
    misses : int
        Consecutive frames without a match.
    agreement : float
        Running mean (0..1) of "this reflector was a consensus inlier"; starts at 0.5.
    direction : (float, float, float), optional
        Last unit line of sight (radar frame), when measured.
    """

    track_id: int
    range_m: float
    time_s: float
    radial_velocity_mps: float = float("nan")
    cos_boresight: float = float("nan")
    hits: int = 1
    misses: int = 0
    agreement: float = 0.5
    direction: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Association:
    """Result of matching one frame's peaks to the tracks.

    Attributes
    ----------
    track_ids : ndarray of int, shape ``(k,)``
        Track of each peak (new tracks get fresh ids).
    consistent : ndarray of bool, shape ``(k,)``
        The peak continued a track seen in an earlier frame.
    agreement : ndarray of float, shape ``(k,)``
        The track's agreement with past consensus (0.5 for new tracks).
    """

    track_ids: np.ndarray
    consistent: np.ndarray
    agreement: np.ndarray


class ReflectorTracker:
    """Tracks of static-reflector range peaks across frames.

    Parameters
    ----------
    bin_m : float
        Range-bin spacing, m.
    gate_bins : float
        Largest distance between a predicted track range and a peak, in bins.
    max_misses : int
        A track unmatched for more than this many consecutive frames is dropped.
    agreement_rate : float
        Update weight of the running agreement (0..1).
    """

    def __init__(
        self,
        bin_m: float,
        *,
        gate_bins: float = 3.0,
        max_misses: int = 3,
        agreement_rate: float = 0.3,
    ) -> None:
        self.bin_m = float(bin_m)
        self.gate_bins = float(gate_bins)
        self.max_misses = int(max_misses)
        self.agreement_rate = float(agreement_rate)
        self.vr_gate_mps = 0.15
        self.vr_gate_rel = 0.1
        self.max_accel_mps2 = 1.0
        self.angle_gate_deg = 8.0
        self.max_yaw_rate_rps = 1.5
        self.tracks: dict[int, Track] = {}
        self._next_id = 0

    def predict(
        self, time_s: float, ego_velocity_mps: float | np.ndarray | None = None
    ) -> dict[int, float]:
        """Predicted range of every track at ``time_s``, m.

        A track moves with the platform: ``-v cos(theta)`` when the last forward ego
        velocity and the track's direction are known, ``-u . v`` for a velocity vector
        ``v`` (radar frame, ``(vx, vy[, vz])``; the radar's rotation does not change the
        range of a static point), else its own last radial velocity, else it stays.
        """
        out = {}
        vec = None
        if ego_velocity_mps is not None and np.ndim(ego_velocity_mps) > 0:
            vec = np.asarray(ego_velocity_mps, dtype=np.float64).reshape(-1).tolist()
            if not all(math.isfinite(x) for x in vec):
                vec = None
            ego_velocity_mps = None
        for tid, tr in self.tracks.items():
            dt = time_s - tr.time_s
            if vec is not None and tr.direction is not None:
                # -u . v in floats (the first len(v) components; np.dot's value)
                vr = -sum(d * x for d, x in zip(tr.direction, vec, strict=False))
            elif (
                ego_velocity_mps is not None
                and math.isfinite(ego_velocity_mps)
                and math.isfinite(tr.cos_boresight)
            ):
                vr = -ego_velocity_mps * tr.cos_boresight
            elif math.isfinite(tr.radial_velocity_mps):
                vr = tr.radial_velocity_mps
            else:
                vr = 0.0
            out[tid] = tr.range_m + vr * dt
        return out

    def predict_direction(
        self,
        track: Track,
        time_s: float,
        velocity_mps: np.ndarray,
        yaw_rate_rps: float | None = None,
    ) -> np.ndarray:
        """Expected unit line of sight of a static track at ``time_s`` (radar frame).

        A static point ``p = r u`` moves in the radar frame by ``-v - omega z x p``: the
        radar's translation and, when the yaw rate is known, its rotation.
        """
        return np.array(self._expected_direction(track, time_s, velocity_mps, yaw_rate_rps))

    @staticmethod
    def _expected_direction(
        track: Track, time_s: float, velocity_mps: np.ndarray, yaw_rate_rps: float | None
    ) -> tuple[float, float, float]:
        """:meth:`predict_direction` in float arithmetic (the same values, without numpy's
        per-call overhead on 3-vectors: it runs per track and frame)."""
        u = tuple(float(x) for x in track.direction)  # type: ignore[union-attr]
        dt = time_s - track.time_s
        v = [0.0, 0.0, 0.0]
        for i, x in enumerate(np.asarray(velocity_mps, dtype=np.float64)[:3].tolist()):
            v[i] = x
        r = track.range_m
        p = [r * u[i] - dt * v[i] for i in range(3)]
        if yaw_rate_rps is not None and math.isfinite(yaw_rate_rps):
            a = -yaw_rate_rps * dt
            c, s = math.cos(a), math.sin(a)
            p = [c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]]
        n = math.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2])
        if n <= 0:
            return u[0], u[1], u[2]
        return p[0] / n, p[1] / n, p[2] / n

    def associate(
        self,
        ranges_m: np.ndarray,
        time_s: float,
        ego_velocity_mps: float | np.ndarray | None = None,
        radial_velocity_mps: np.ndarray | None = None,
        directions: np.ndarray | None = None,
        yaw_rate_rps: float | None = None,
    ) -> Association:
        """Match peaks to tracks (greedy, nearest first, one peak per track).

        Parameters
        ----------
        ranges_m : ndarray, shape ``(k,)``
            Ranges of this frame's peaks, strongest first, m.
        time_s : float
            Time of the frame, s.
        ego_velocity_mps : float or ndarray, optional
            Last fused forward velocity, or velocity vector (for the prediction).
        radial_velocity_mps : ndarray, shape ``(k,)``, optional
            Measured radial velocity of each peak: a peak continues a track only when it
            is within ``vr_gate_mps + vr_gate_rel |v_r| + max_accel_mps2 dt`` of the
            track's last radial velocity (a static reflector's changes only with the
            platform's acceleration and its direction), so a person walking through a
            static reflector's range bin does not take over its track.
        directions : ndarray, shape ``(k, 3)``, optional
            Unit line of sight of each peak (radar frame, REP 103). With a velocity
            vector, a peak continues a track only within ``angle_gate_deg`` of the
            direction :meth:`predict_direction` expects (plus ``max_yaw_rate_rps dt``
            when the yaw rate is unknown), so a reflector of the same range elsewhere
            does not take over a track while the platform turns.
        yaw_rate_rps : float, optional
            The platform's yaw rate when known (counter-clockwise).
        """
        r = np.asarray(ranges_m, dtype=np.float64).reshape(-1)
        k = r.size
        ids = np.full(k, -1, dtype=np.intp)
        consistent = np.zeros(k, dtype=bool)
        agreement = np.full(k, 0.5)
        pred = self.predict(time_s, ego_velocity_mps)
        gate = self.gate_bins * self.bin_m
        vr = None if radial_velocity_mps is None else np.asarray(radial_velocity_mps, float)
        pairs = sorted((abs(r[i] - pr), i, tid) for i in range(k) for tid, pr in pred.items())
        vec = None
        if (
            ego_velocity_mps is not None
            and np.ndim(ego_velocity_mps) > 0
            and directions is not None
        ):
            vec = np.asarray(ego_velocity_mps, dtype=np.float64).reshape(-1)
            if not np.all(np.isfinite(vec)):
                vec = None
        if vec is not None and directions is not None:
            dir_ok = np.all(np.isfinite(directions), axis=1).tolist()
            dir_rows = np.asarray(directions, dtype=np.float64).tolist()
            expected: dict[int, tuple[float, float, float]] = {}  # each track's, once
        used_tracks: set[int] = set()
        for dist, i, tid in pairs:
            if dist > gate:
                break
            if ids[i] >= 0 or tid in used_tracks:
                continue
            tr = self.tracks[tid]
            if vr is not None and math.isfinite(vr[i]) and math.isfinite(tr.radial_velocity_mps):
                dt = abs(time_s - tr.time_s)
                lim = (
                    self.vr_gate_mps
                    + self.vr_gate_rel * abs(tr.radial_velocity_mps)
                    + self.max_accel_mps2 * dt
                )
                if abs(vr[i] - tr.radial_velocity_mps) > lim:
                    continue
            if (
                vec is not None
                and directions is not None
                and tr.direction is not None
                and dir_ok[i]
            ):
                dt = abs(time_s - tr.time_s)
                expect = expected.get(tid)
                if expect is None:
                    expect = self._expected_direction(tr, time_s, vec, yaw_rate_rps)
                    expected[tid] = expect
                dot = sum(e * d for e, d in zip(expect, dir_rows[i], strict=True))
                cos_off = min(max(dot, -1.0), 1.0)
                spin = 0.0 if yaw_rate_rps is not None else self.max_yaw_rate_rps * dt
                if math.degrees(math.acos(cos_off)) > self.angle_gate_deg + math.degrees(spin):
                    continue
            ids[i] = tid
            used_tracks.add(tid)
            consistent[i] = True
            agreement[i] = self.tracks[tid].agreement
        for i in range(k):
            if ids[i] < 0:
                ids[i] = self._next_id
                self._next_id += 1
        return Association(ids, consistent, agreement)

    def update(
        self,
        association: Association,
        ranges_m: np.ndarray,
        time_s: float,
        radial_velocity_mps: np.ndarray,
        cos_boresight: np.ndarray,
        inlier: np.ndarray | None,
        directions: np.ndarray | None = None,
    ) -> None:
        """Store this frame's measurements in the tracks and age the others.

        Parameters
        ----------
        association : Association
            From :meth:`associate` for the same peaks.
        ranges_m, radial_velocity_mps, cos_boresight : ndarray, shape ``(k,)``
        inlier : ndarray of bool, shape ``(k,)``, optional
            Whether each peak agreed with the fused velocity (None: no consensus this
            frame, agreement unchanged).
        directions : ndarray, shape ``(k, 3)``, optional
            Unit line of sight of each peak in the radar frame (x forward, y left, z up).
        """
        seen = set()
        # Python floats of the rows, once (the same values as float() of each element)
        ranges = np.asarray(ranges_m, dtype=np.float64).reshape(-1).tolist()
        vr = np.asarray(radial_velocity_mps, dtype=np.float64).reshape(-1).tolist()
        cos_b = np.asarray(cos_boresight, dtype=np.float64).reshape(-1).tolist()
        agrees = None if inlier is None else np.asarray(inlier, dtype=float).tolist()
        rows = dir_ok = None
        if directions is not None:
            rows = np.asarray(directions, dtype=np.float64).tolist()
            dir_ok = np.isfinite(directions).all(axis=1).tolist()
        for i, tid in enumerate(association.track_ids.tolist()):
            seen.add(tid)
            tr = self.tracks.get(tid)
            if tr is None:
                tr = Track(tid, ranges[i], time_s)
                self.tracks[tid] = tr
            else:
                tr.hits += 1
                tr.misses = 0
                tr.range_m = ranges[i]
                tr.time_s = time_s
            tr.radial_velocity_mps = vr[i]
            tr.cos_boresight = cos_b[i]
            if rows is not None and dir_ok is not None and dir_ok[i]:
                tr.direction = tuple(rows[i])
            if agrees is not None:
                tr.agreement += self.agreement_rate * (agrees[i] - tr.agreement)
        for tid in list(self.tracks):
            if tid not in seen:
                tr = self.tracks[tid]
                tr.misses += 1
                if tr.misses > self.max_misses:
                    del self.tracks[tid]

    def reset(self) -> None:
        """Forget every track."""
        self.tracks.clear()
