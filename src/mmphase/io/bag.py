"""Write ROS 2 messages to MCAP files and rosbag2 bags, atomically.

:class:`RosBagWriter` writes CDR-serialised ROS 2 messages (built by
:mod:`mmphase.io.ros`) either to one ``.mcap`` file (``mcap`` writer, profile
``ros2``, schemas in ``ros2msg`` encoding: what ``ros2 bag``, Foxglove and PlotJuggler
read) or to a rosbag2 directory (``rosbags`` writer, SQLite3 storage, metadata version 8,
what ``ros2 bag play`` takes). :class:`EstimateRosWriter` turns ``mmphase estimate``'s
per-frame results into the twist / status / point-cloud topics, :func:`write_odometry`
a trajectory into ``nav_msgs/msg/Odometry`` plus ``/tf``.

Atomic writes: an MCAP goes to ``PATH.tmp`` and is renamed when complete; a rosbag2 bag
is written inside a hidden temporary directory beside it and moved to its name when
complete; :meth:`RosBagWriter.abort` (or an exception in a ``with`` block) leaves nothing.
"""

from __future__ import annotations

import contextlib
import math
import os
import sqlite3
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.errors import DataError
from mmphase.files import PendingFile
from mmphase.files.atomic import blocked_signals, forget_temp_dir, temp_dir
from mmphase.io import ROS_INSTALL_HINT, ros

__all__ = [
    "ROS_FORMATS",
    "EstimateRosWriter",
    "OdometryFrames",
    "OdometryPoses",
    "RosBagWriter",
    "bag_path",
    "check_bag_output",
    "write_odometry",
]

ROS_FORMATS = ("mcap", "rosbag2")


def bag_path(path: str | os.PathLike[str], format: str) -> Path:
    """Where a bag of ``format`` named ``path`` goes: ``path`` itself, except that a
    rosbag2 bag asked for as ``NAME.db3`` is the directory ``NAME`` (holding
    ``NAME/NAME.db3`` and ``NAME/metadata.yaml``, as ``ros2 bag record -o NAME`` does)."""
    p = Path(path)
    if format == "rosbag2" and p.suffix.lower() == ".db3":
        return p.with_suffix("")
    return p


def check_bag_output(path: str | os.PathLike[str], format: str) -> Path:
    """Check that a bag can be written at ``path`` before any work; returns its path.

    Raises
    ------
    DataError
        Unknown format, parent directory missing, an MCAP path that is a directory, or a
        rosbag2 directory that exists already.
    """
    if format not in ROS_FORMATS:
        raise DataError(f"{path}: unknown bag format {format!r}; use mcap or rosbag2")
    p = bag_path(path, format)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise DataError(f"{p}: the directory {parent} does not exist")
    if format == "mcap" and p.is_dir():
        raise DataError(f"{p}: is a directory")
    if format == "rosbag2" and p.exists():
        raise DataError(f"{p}: exists; a rosbag2 bag is a new directory (remove it first)")
    return p


def _write_error(path: Path, exc: BaseException) -> DataError:
    """A bag that could not be written, as one line (a full disk, a file-size limit)."""
    reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
    return DataError(f"{path}: cannot write: {reason}")


class RosBagWriter:
    """Write ROS 2 messages to an MCAP file or a rosbag2 directory.

    Parameters
    ----------
    path : path-like
        ``.mcap`` file, or the rosbag2 directory (``NAME.db3`` -> directory ``NAME``).
    format : {"mcap", "rosbag2"}

    Examples
    --------
    >>> import tempfile, os
    >>> from mmphase.io import ros
    >>> path = os.path.join(tempfile.mkdtemp(), "x.mcap")
    >>> with RosBagWriter(path, "mcap") as bag:
    ...     bag.write("/mmphase/twist", ros.twist_message({"velocity_mps": 0.5}, 10**9))
    >>> bag.count
    1
    """

    def __init__(self, path: str | os.PathLike[str], format: str) -> None:
        self.format = format
        self.path = check_bag_output(path, format)
        self.count = 0
        self._channels: dict[str, Any] = {}
        self._schemas: dict[str, int] = {}
        self._closed = False
        try:
            if format == "mcap":
                try:
                    from mcap.writer import Writer as McapWriter
                except ImportError:
                    raise DataError(f"MCAP output needs mcap ({ROS_INSTALL_HINT})") from None
                ros.typestore()  # fail early without rosbags
                self._pending = PendingFile(self.path)
                self.tmp = self._pending.tmp
                self._fh = open(self.tmp, "wb")  # noqa: SIM115
                self._mcap = McapWriter(self._fh)
                self._mcap.start(profile="ros2", library="mmphase")
            else:
                try:
                    from rosbags.rosbag2 import Writer as Rosbag2Writer
                except ImportError:
                    raise DataError(f"rosbag2 output needs rosbags ({ROS_INSTALL_HINT})") from None
                self._tmpdir = temp_dir(self.path)  # removed by cleanup_temp_files too
                self.tmp = self._tmpdir / self.path.name
                self._bag = Rosbag2Writer(self.tmp, version=8)
                self._bag.open()
        except (OSError, sqlite3.Error) as exc:  # a full disk in rosbag2's SQLite
            self.abort()
            raise _write_error(self.path, exc) from None

    def _channel(self, topic: str, msgtype: str) -> Any:
        key = topic
        ch = self._channels.get(key)
        if ch is not None:
            if ch[1] != msgtype:
                raise ValueError(f"{topic}: already carries {ch[1]}, not {msgtype}")
            return ch[0]
        handle: Any
        if self.format == "mcap":
            sid = self._schemas.get(msgtype)
            if sid is None:
                sid = self._mcap.register_schema(
                    name=msgtype,
                    encoding="ros2msg",
                    data=ros.message_definition(msgtype).encode(),
                )
                self._schemas[msgtype] = sid
            handle = self._mcap.register_channel(topic=topic, message_encoding="cdr", schema_id=sid)
        else:
            handle = self._bag.add_connection(topic, msgtype, typestore=ros.typestore())
        self._channels[key] = (handle, msgtype)
        return handle

    def write(self, topic: str, message: Any, stamp_ns: int | None = None) -> None:
        """Append one message (a ``rosbags`` message object) on ``topic``.

        ``stamp_ns`` (the bag's receive/log time) defaults to the message header's stamp
        (or the first transform's for ``/tf``).
        """
        if message is None:
            return
        if stamp_ns is None:
            stamp_ns = _stamp_of(message)
        handle = self._channel(topic, message.__msgtype__)
        data = ros.serialize(message)
        if self.format == "mcap":
            self._mcap.add_message(
                channel_id=handle,
                log_time=int(stamp_ns),
                data=data,
                publish_time=int(stamp_ns),
                sequence=self.count,
            )
        else:
            try:
                self._bag.write(handle, int(stamp_ns), data)
            except sqlite3.Error as exc:
                self.abort()
                raise _write_error(self.path, exc) from None
        self.count += 1

    def close(self) -> None:
        """Finish the bag and move it to its final name."""
        if self._closed:
            return
        self._closed = True
        try:
            if self.format == "mcap":
                self._mcap.finish()
                self._fh.close()
                self._pending.commit()
            else:
                try:
                    self._bag.close()
                except sqlite3.Error as exc:
                    raise _write_error(self.path, exc) from None
                if self.path.exists():
                    raise DataError(f"{self.path}: appeared while writing; left in {self.tmp}")
                with blocked_signals():
                    os.rename(self.tmp, self.path)
                forget_temp_dir(self._tmpdir)
        except BaseException:
            self._closed = False
            self.abort()
            raise

    def abort(self) -> None:
        """Drop everything written."""
        if self._closed:
            return
        self._closed = True
        if self.format == "mcap":
            fh = getattr(self, "_fh", None)
            if fh is not None:
                fh.close()
            pending = getattr(self, "_pending", None)
            if pending is not None:
                pending.discard()
        else:
            bag = getattr(self, "_bag", None)
            if bag is not None:
                with contextlib.suppress(Exception):
                    bag.close()
            tmpdir = getattr(self, "_tmpdir", None)
            if tmpdir is not None:
                forget_temp_dir(tmpdir)

    def __enter__(self) -> RosBagWriter:
        return self

    def __exit__(self, exc_type: Any, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _stamp_of(message: Any) -> int:
    header = getattr(message, "header", None)
    if header is None and getattr(message, "transforms", None):
        header = message.transforms[0].header
    if header is None:
        raise ValueError(f"{message.__msgtype__} has no header: give stamp_ns")
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _row_of(item: Any) -> dict[str, Any]:
    if isinstance(item, Mapping):
        return dict(item)
    return item.row()


class EstimateRosWriter:
    """``mmphase estimate``'s per-frame results as ROS 2 messages in a bag.

    Per frame: ``/mmphase/twist`` (``TwistWithCovarianceStamped``; only frames with an
    estimate), ``/mmphase/status`` (``DiagnosticArray``, every frame) and, unless
    ``reflectors=False``, ``/mmphase/reflectors`` (``PointCloud2``, every frame, possibly
    empty). Same interface as :class:`mmphase.io.tables.TableWriter` (``write``, ``close``,
    ``abort``, ``count``) so that ``estimate`` can use either.

    Parameters
    ----------
    path : path-like
    format : {"mcap", "rosbag2"}
    frame_id : str
        Header frame id (default ``radar``).
    stamps : callable, optional
        ``(frame, time_s) -> stamp_ns``; default the radar time ``round(time_s * 1e9)``.
    reflectors : bool
        Also write the point clouds.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        format: str = "mcap",
        *,
        frame_id: str = ros.FRAME_ID,
        stamps: Callable[[int, float], int] | None = None,
        reflectors: bool = True,
    ) -> None:
        if not frame_id or any(c.isspace() for c in frame_id):
            raise DataError(f"frame id {frame_id!r} must be non-empty without spaces")
        self.bag = RosBagWriter(path, format)
        self.path = self.bag.path
        self.frame_id = frame_id
        self.stamps = stamps or radar_stamp
        self.reflectors = reflectors
        self.count = 0

    def write(self, item: Any) -> None:
        """Write the messages of one frame (a ``FrameEstimate`` or an estimate row)."""
        row = _row_of(item)
        frame = int(row.get("frame", self.count))
        stamp = int(self.stamps(frame, float(row.get("time_s", math.nan))))
        topics = ros.TOPICS
        self.bag.write(topics["twist"][0], ros.twist_message(row, stamp, self.frame_id), stamp)
        self.bag.write(topics["status"][0], ros.status_message(row, stamp, self.frame_id), stamp)
        if self.reflectors:
            refl = getattr(item, "reflectors", None) or []
            msg = ros.pointcloud_message(ros.reflector_points(refl), stamp, self.frame_id)
            self.bag.write(topics["reflectors"][0], msg, stamp)
        self.count += 1

    def close(self) -> None:
        self.bag.close()

    def abort(self) -> None:
        self.bag.abort()

    def __enter__(self) -> EstimateRosWriter:
        return self

    def __exit__(self, exc_type: Any, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def radar_stamp(frame: int, time_s: float) -> int:
    """Radar time stamp: the frame start ``time_s`` (s from the first frame) in ns."""
    if not math.isfinite(time_s) or time_s < 0:
        raise DataError(f"frame {frame}: time {time_s} s cannot be a stamp")
    return round(time_s * 1e9)


@dataclass(frozen=True, eq=False)
class OdometryPoses:
    """A trajectory to write as ``nav_msgs/msg/Odometry``.

    Parameters
    ----------
    time_s : ndarray, shape ``(n,)``
        Seconds (radar time from the first frame, or absolute), non-negative.
    position : ndarray, shape ``(n, 3)``
        m, in the odometry frame (REP 103 axes, origin at the first frame).
    quaternion : ndarray, shape ``(n, 4)``
        ``(x, y, z, w)``, unit norm.
    pose_covariance : ndarray, shape ``(n, 6, 6)``, optional
        Over ``(x, y, z, roll, pitch, yaw)``; default :data:`ros.UNOBSERVED_VARIANCE`
        on the diagonal.
    twist : ndarray, shape ``(n, 6)``, optional
        Velocities ``(vx, vy, vz, wx, wy, wz)`` in the child frame.
    twist_covariance : ndarray, shape ``(n, 6, 6)``, optional
    stamps_ns : ndarray of int, shape ``(n,)``, optional
        The stamp of each pose, ns (e.g. wall-clock time from a frame-time log); default
        ``round(time_s * 1e9) + time_origin_ns``.
    """

    time_s: np.ndarray
    position: np.ndarray
    quaternion: np.ndarray
    pose_covariance: np.ndarray | None = None
    twist: np.ndarray | None = None
    twist_covariance: np.ndarray | None = None
    stamps_ns: np.ndarray | None = None


@dataclass(frozen=True)
class OdometryFrames:
    """The frames an odometry bag names: poses of ``child_frame_id`` in ``frame_id``,
    and (with ``tf``) the transform between them on ``/tf``."""

    frame_id: str = ros.ODOM_FRAME_ID
    child_frame_id: str = ros.FRAME_ID
    tf: bool = True


def _odometry_arrays(poses: OdometryPoses, time_origin_ns: int) -> dict[str, Any]:
    """The poses as checked arrays (``pos``, ``q``, ``pc``, ``tw``, ``tc``) and their stamps."""
    t = np.asarray(poses.time_s, dtype=np.float64).reshape(-1)
    n = t.size
    pos = np.asarray(poses.position, dtype=np.float64).reshape(n, 3)
    q = np.asarray(poses.quaternion, dtype=np.float64).reshape(n, 4)
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(pos)) and np.all(np.isfinite(q))):
        raise DataError("odometry: times, positions and quaternions must be finite")
    if poses.stamps_ns is None:
        stamps = [round(x * 1e9) + int(time_origin_ns) for x in t]
    else:
        stamps = [int(x) for x in np.asarray(poses.stamps_ns).reshape(-1)]
        if len(stamps) != n:
            raise DataError(f"odometry: {len(stamps)} stamps for {n} poses")
    if n and min(stamps) < 0:
        raise DataError("odometry: negative time stamps")
    norm = np.linalg.norm(q, axis=1)
    if n and np.any(np.abs(norm - 1) > 1e-6):
        raise DataError("odometry: quaternions must have unit norm")

    def rows(a: np.ndarray | None, shape: tuple[int, ...]) -> list[Any]:
        return [None] * n if a is None else list(np.asarray(a).reshape(n, *shape))

    return {
        "stamps": stamps,
        "pos": pos,
        "q": q,
        "pc": rows(poses.pose_covariance, (6, 6)),
        "tw": rows(poses.twist, (6,)),
        "tc": rows(poses.twist_covariance, (6, 6)),
    }


def write_odometry(
    path: str | os.PathLike[str],
    poses: OdometryPoses,
    *,
    format: str | None = None,
    frames: OdometryFrames = OdometryFrames(),
    time_origin_ns: int = 0,
) -> int:
    """Write a trajectory as ``nav_msgs/msg/Odometry`` on ``/mmphase/odometry`` and (with
    ``frames.tf``) the transform ``frame_id -> child_frame_id`` on ``/tf``.

    Parameters
    ----------
    path : path-like
        ``.mcap`` file, or a rosbag2 directory (``format="rosbag2"`` or ``NAME.db3``).
    poses : OdometryPoses
    format : {"mcap", "rosbag2"}, optional
        Default from the suffix (``.mcap``; ``.db3``: rosbag2).
    frames : OdometryFrames
        The frame names, and whether to write ``/tf``.
    time_origin_ns : int
        Added to every stamp (without ``poses.stamps_ns``).

    Returns
    -------
    int
        Messages written.
    """
    a = _odometry_arrays(poses, time_origin_ns)
    fmt = format or _format_of(path)
    topic_odom, topic_tf = ros.TOPICS["odometry"][0], ros.TOPICS["tf"][0]
    ids = (frames.frame_id, frames.child_frame_id)
    with RosBagWriter(path, fmt) as bag:
        for i, stamp in enumerate(a["stamps"]):
            pos, q = a["pos"][i], a["q"][i]
            odom = ros.odometry_message(stamp, pos, q, a["pc"][i], a["tw"][i], a["tc"][i], *ids)
            bag.write(topic_odom, odom, stamp)
            if frames.tf:
                bag.write(topic_tf, ros.tf_message(stamp, pos, q, *ids))
    return bag.count


def _format_of(path: str | os.PathLike[str]) -> str:
    suffix = Path(path).suffix.lower()
    if suffix == ".mcap":
        return "mcap"
    if suffix == ".db3":
        return "rosbag2"
    raise DataError(f"{path}: suffix {suffix or '(none)'!r} names no bag format (.mcap, .db3)")


def pose_covariance_6x6(cov_xyz_yaw: np.ndarray) -> np.ndarray:
    """ROS pose covariances ``(n, 6, 6)`` over ``(x, y, z, roll, pitch, yaw)`` from
    covariances ``(n, 4, 4)`` over ``(x, y, z, yaw)``.

    Roll and pitch are unobserved (:data:`ros.UNOBSERVED_VARIANCE`); an axis whose
    variance is NaN (unknown) too, with its cross terms zero.
    """
    c4 = np.asarray(cov_xyz_yaw, dtype=np.float64).reshape(-1, 4, 4)
    out = np.zeros((c4.shape[0], 6, 6))
    idx = np.array([0, 1, 2, 5])
    out[:, idx[:, None], idx[None, :]] = np.nan_to_num(c4, nan=0.0)
    for k, axis in enumerate(idx):
        bad = ~np.isfinite(c4[:, k, k])
        out[bad, axis, :] = 0.0
        out[bad, :, axis] = 0.0
        out[bad, axis, axis] = ros.UNOBSERVED_VARIANCE
    out[:, 3, 3] = out[:, 4, 4] = ros.UNOBSERVED_VARIANCE
    return out


def odometry_twists(odo: Any, velocities: Any) -> tuple[np.ndarray, np.ndarray]:
    """Per-pose twists and covariances of the radar frame from the estimate it integrated.

    Parameters
    ----------
    odo : mmphase.odometry.integrate.Odometry
        ``N`` poses.
    velocities : mmphase.odometry.integrate.FrameVelocities
        The estimate (matched to the poses by frame number).

    Returns
    -------
    twist : ndarray, shape ``(N, 6)``
        ``(vx, vy, vz, 0, 0, wz)`` in the radar frame, m/s and rad/s (0 where unobserved).
    covariance : ndarray, shape ``(N, 6, 6)``
        :func:`ros.twist_covariance` of the estimate's standard deviations and
        correlations (``velocity_xy_corr``, ...); axes the estimate did not observe (no
        ``vy`` / ``vz`` column, no yaw rate, a frame without an estimate) carry
        :data:`ros.UNOBSERVED_VARIANCE` and no cross terms.
    """
    frames = np.asarray(velocities.frame)
    n = len(odo.frame)
    twist = np.zeros((n, 6))
    cov = np.repeat(ros.twist_covariance([np.nan] * 3)[None], n, axis=0)
    for i, f in enumerate(np.asarray(odo.frame)):
        k = int(np.searchsorted(frames, f))
        if k >= frames.size or frames[k] != f or not np.isfinite(velocities.vx[k]):
            continue
        lin = [velocities.vx[k], velocities.vy[k], velocities.vz[k]]
        std = [
            velocities.vx_std[k],
            velocities.vy_std[k] if velocities.has_vy else np.nan,
            velocities.vz_std[k] if velocities.has_vz else np.nan,
        ]
        for axis in range(3):
            if np.isfinite(lin[axis]) and (axis == 0 or np.isfinite(std[axis])):
                twist[i, axis] = lin[axis]
            else:
                std[axis] = np.nan
        w, ws = velocities.yaw_rate[k], velocities.yaw_rate_std[k]
        if np.isfinite(w):
            twist[i, 5] = w
        else:
            ws = np.nan
        corr = None if velocities.correlation is None else velocities.correlation[k]
        cov[i] = ros.twist_covariance(std, ws, corr)
    return twist, cov


def write_odometry_result(
    odo: Any,
    path: str | os.PathLike[str],
    format: str | None = None,
    velocities: Any = None,
    stamps: Callable[[int, float], int] | None = None,
) -> int:
    """Write a :class:`mmphase.odometry.integrate.Odometry` with :func:`write_odometry` (its radar
    times, positions, yaw quaternions and ``(x, y, z, yaw)`` covariance) and, given the
    :class:`mmphase.odometry.integrate.FrameVelocities` it integrated, the radar's twist
    (:func:`odometry_twists`). ``stamps``: ``(frame, time_s) -> stamp_ns`` (the
    function :class:`EstimateRosWriter` takes, so that a pose and the twist of the same
    frame carry the same stamp); default radar time."""
    twist = twist_cov = None
    if velocities is not None:
        twist, twist_cov = odometry_twists(odo, velocities)
    stamps_ns = None
    if stamps is not None:
        stamps_ns = np.array(
            [int(stamps(int(f), float(t))) for f, t in zip(odo.frame, odo.time_s, strict=True)],
            dtype=np.int64,
        )
    poses = OdometryPoses(
        odo.time_s,
        odo.position,
        odo.quaternions(),
        pose_covariance=pose_covariance_6x6(odo.covariance),
        twist=twist,
        twist_covariance=twist_cov,
        stamps_ns=stamps_ns,
    )
    return write_odometry(path, poses, format=format)
