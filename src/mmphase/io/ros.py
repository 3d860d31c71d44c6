"""ROS 2 messages of mmphase's outputs, built with the ``rosbags`` type store (no ROS install).

Topics and types (all in the radar frame of REP 103: ``x`` forward along the boresight,
``y`` left, ``z`` up; yaw counter-clockwise seen from above):

============================  ==========================================  =============
topic                         type                                        frame id
============================  ==========================================  =============
``/mmphase/twist``            ``geometry_msgs/msg/TwistWithCovarianceStamped``  ``radar``
``/mmphase/status``           ``diagnostic_msgs/msg/DiagnosticArray``     ``radar``
``/mmphase/reflectors``       ``sensor_msgs/msg/PointCloud2``             ``radar``
``/mmphase/odometry``         ``nav_msgs/msg/Odometry``                   ``odom`` -> ``radar``
``/tf``                       ``tf2_msgs/msg/TFMessage``                  ``odom`` -> ``radar``
``/mmphase/range_doppler``    ``sensor_msgs/msg/Image`` (live view)       ``radar``
============================  ==========================================  =============

Covariance convention
---------------------
The 6x6 twist covariance is row-major over ``(vx, vy, vz, wx, wy, wz)`` (the ROS order).
An observed axis carries its estimated variance (the square of the table's ``*_std_*``
column); an axis the estimator does not observe (``vy``, ``vz``, ``wz`` of a forward-only
estimate; ``wx``, ``wy`` always) carries :data:`UNOBSERVED_VARIANCE` (1e6, i.e. a standard
deviation of 1000 m/s or rad/s), so that a filter such as robot_localization, which fuses
the whole measurement and weighs it by its covariance, takes no information from it. A
zero variance would claim a perfect measurement and is never written. The off-diagonal
terms of the observed axes are ``rho_ij s_i s_j``, ``rho`` from the table's correlation
columns (``velocity_xy_corr``, ``velocity_y_yaw_rate_corr``, ...; see
:mod:`mmphase.velocity.covariance`): the planar/3-D fit couples ``vx``, ``vy``, ``vz``, and
a diff-drive yaw rate is a linear function of ``(vx, vy)``. An unobserved axis has no
cross terms. The matrix is symmetric positive semi-definite (the correlations are
projected onto a valid correlation matrix when they are not); it is singular when the
yaw rate is a function of the velocity (diff-drive), as a state estimator's innovation
covariance ``H P H^T + R`` stays invertible with its own state covariance.

Examples
--------
>>> import numpy as np
>>> cov = twist_covariance([0.01, np.nan, np.nan], np.nan)
>>> float(cov[0, 0]), float(cov[1, 1]) == UNOBSERVED_VARIANCE, float(cov[5, 5]) == 1e6
(0.0001, True, True)
>>> np.round(reflector_xyz(np.array([2.0]), np.array([30.0]), np.array([0.0])), 3).tolist()
[[1.732, -1.0, 0.0]]
"""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from mmphase.errors import DataError
from mmphase.io import ROS_INSTALL_HINT

__all__ = [
    "FRAME_ID",
    "ODOM_FRAME_ID",
    "POINT_DTYPE",
    "TOPICS",
    "UNOBSERVED_VARIANCE",
    "image_message",
    "message_definition",
    "odometry_message",
    "pointcloud_message",
    "reflector_points",
    "reflector_xyz",
    "serialize",
    "status_message",
    "tf_message",
    "twist_covariance",
    "twist_message",
    "twist_of_row",
    "typestore",
]

FRAME_ID = "radar"
"""Default frame id of the radar's messages."""

ODOM_FRAME_ID = "odom"
"""Default fixed frame of odometry (REP 105)."""

UNOBSERVED_VARIANCE = 1.0e6
"""Variance written for an axis the estimator does not observe, (m/s)^2 or (rad/s)^2."""

TOPICS = {
    "twist": ("/mmphase/twist", "geometry_msgs/msg/TwistWithCovarianceStamped"),
    "status": ("/mmphase/status", "diagnostic_msgs/msg/DiagnosticArray"),
    "reflectors": ("/mmphase/reflectors", "sensor_msgs/msg/PointCloud2"),
    "odometry": ("/mmphase/odometry", "nav_msgs/msg/Odometry"),
    "tf": ("/tf", "tf2_msgs/msg/TFMessage"),
    "range_doppler": ("/mmphase/range_doppler", "sensor_msgs/msg/Image"),
}
"""Name -> (topic, message type) of everything mmphase publishes."""

POINT_DTYPE = np.dtype(
    {
        "names": ["x", "y", "z", "radial_velocity", "snr", "used"],
        "formats": ["<f4", "<f4", "<f4", "<f4", "<f4", "u1"],
        "offsets": [0, 4, 8, 12, 16, 20],
        "itemsize": 24,
    }
)
"""One reflector of the point cloud: position (m, REP 103 radar frame), radial velocity
(m/s, positive receding), SNR (dB), used in the fused velocity (1/0); 24 bytes, little
endian, 3 padding bytes at the end."""

# vector columns another part of mmphase may add to the estimate table
_LINEAR = (
    ("velocity_mps", "velocity_std_mps"),
    ("velocity_y_mps", "velocity_y_std_mps"),
    ("velocity_z_mps", "velocity_z_std_mps"),
)
_YAW = ("yaw_rate_rps", "yaw_rate_std_rps")


@functools.cache
def typestore() -> Any:
    """The ROS 2 Humble type store of ``rosbags`` (message classes, CDR serialiser).

    Raises
    ------
    DataError
        ``rosbags`` is not installed (the message says how to install it).
    """
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise DataError(f"ROS 2 output needs rosbags ({ROS_INSTALL_HINT})") from None
    return get_typestore(Stores.ROS2_HUMBLE)


def _types() -> Any:
    return typestore().types


def serialize(message: Any) -> bytes:
    """CDR bytes (little endian, with the encapsulation header) of a message."""
    return bytes(typestore().serialize_cdr(message, message.__msgtype__))


@functools.cache
def message_definition(msgtype: str) -> str:
    """The ``ros2msg`` definition of ``msgtype`` with its dependencies (the text MCAP
    schemas and rosbag2 metadata carry)."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text


def _header(stamp_ns: int, frame_id: str) -> Any:
    t = _types()
    if stamp_ns < 0:
        raise DataError(f"negative time stamp {stamp_ns} ns")
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    if sec > 2**31 - 1:
        raise DataError(f"time stamp {stamp_ns} ns beyond the int32 seconds of ROS 2")
    time = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    return t["std_msgs/msg/Header"](stamp=time, frame_id=frame_id)


def _float(x: Any) -> float:
    """``float(x)``, NaN for None or anything that is not a number."""
    try:
        f = float(x)
    except (TypeError, ValueError):
        return math.nan
    return f


_TWIST_AXES = (0, 1, 2, 5)
"""Indices of ``(vx, vy, vz, wz)`` (:data:`mmphase.velocity.covariance.AXES`) in the ROS
twist order ``(vx, vy, vz, wx, wy, wz)``."""


def twist_covariance(
    linear_std: Sequence[float],
    yaw_rate_std: float = math.nan,
    correlation: np.ndarray | None = None,
) -> np.ndarray:
    """Twist covariance, shape ``(6, 6)``, of standard deviations and correlations.

    Parameters
    ----------
    linear_std : sequence of 3 float
        Standard deviations of ``vx, vy, vz``, m/s; NaN (or inf, negative) for an axis
        that was not observed.
    yaw_rate_std : float
        Standard deviation of ``wz``, rad/s; NaN when not observed.
    correlation : ndarray, shape ``(4, 4)``, optional
        Correlation coefficients over ``(vx, vy, vz, wz)``
        (:func:`mmphase.velocity.covariance.correlation_matrix`); default none (diagonal).

    Returns
    -------
    ndarray, shape ``(6, 6)``
        Diagonal: the variances, :data:`UNOBSERVED_VARIANCE` for unobserved axes (``wx``
        and ``wy`` always); off the diagonal ``rho_ij s_i s_j`` between observed axes,
        zero for an unobserved one. Symmetric positive semi-definite.
    """
    from mmphase.velocity.covariance import covariance_of, nearest_correlation

    lin = [_float(s) for s in linear_std]
    if len(lin) != 3:
        raise ValueError("linear_std must have 3 entries")
    std4 = np.asarray([*lin, _float(yaw_rate_std)])
    observed = np.isfinite(std4) & (std4 >= 0)
    s = np.where(observed, std4, 0.0)
    var = np.full(6, UNOBSERVED_VARIANCE)
    var[list(_TWIST_AXES)] = np.where(observed, s * s, UNOBSERVED_VARIANCE)
    cov = np.diag(var)
    if correlation is None:
        return cov
    r = np.asarray(correlation, dtype=np.float64).reshape(4, 4)
    r = np.clip(np.nan_to_num(r, nan=0.0), -1.0, 1.0)
    keep = np.outer(observed, observed)
    r = np.where(keep, r, 0.0)
    np.fill_diagonal(r, 1.0)
    c4 = covariance_of(s, nearest_correlation(r))
    idx = np.asarray(_TWIST_AXES)
    block = cov[idx[:, None], idx[None, :]]
    cov[idx[:, None], idx[None, :]] = np.where(keep, c4, block)
    return cov


def twist_of_row(row: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """Linear/angular velocity and covariance of one estimate-table row.

    Parameters
    ----------
    row : mapping
        The estimate row (``velocity_mps``, ``velocity_std_mps`` and, when present, the
        vector columns ``velocity_y_mps``, ``velocity_y_std_mps``, ``velocity_z_mps``,
        ``velocity_z_std_mps``, ``yaw_rate_rps``, ``yaw_rate_std_rps``, and the
        correlation columns ``velocity_xy_corr``, ... of
        :data:`mmphase.velocity.covariance.CORRELATION_COLUMNS`; missing or empty: 0).

    Returns
    -------
    (twist, covariance) or None
        ``twist``: shape ``(6,)``, ``(vx, vy, vz, wx, wy, wz)`` (0 for unobserved axes);
        ``covariance``: :func:`twist_covariance`. None when the frame has no forward
        velocity (no estimate: nothing is published).
    """
    from mmphase.velocity.covariance import CORRELATION_COLUMNS, correlation_matrix

    vx = _float(row.get("velocity_mps"))
    if not math.isfinite(vx):
        return None
    twist = np.zeros(6)
    stds = []
    for axis, (vcol, scol) in enumerate(_LINEAR):
        v = _float(row.get(vcol))
        s = _float(row.get(scol))
        if math.isfinite(v):
            twist[axis] = v
            stds.append(s)
        else:
            stds.append(math.nan)
    w = _float(row.get(_YAW[0]))
    ws = math.nan
    if math.isfinite(w):
        twist[5] = w
        ws = _float(row.get(_YAW[1]))
    corr = correlation_matrix(row) if any(c in row for c in CORRELATION_COLUMNS) else None
    return twist, twist_covariance(stds, ws, corr)


def twist_message(row: Mapping[str, Any], stamp_ns: int, frame_id: str = FRAME_ID) -> Any:
    """``geometry_msgs/msg/TwistWithCovarianceStamped`` of an estimate row, or None when
    the frame has no estimate (see :func:`twist_of_row`)."""
    got = twist_of_row(row)
    if got is None:
        return None
    twist, cov = got
    t = _types()
    vec = t["geometry_msgs/msg/Vector3"]
    tw = t["geometry_msgs/msg/Twist"](
        linear=vec(x=twist[0], y=twist[1], z=twist[2]),
        angular=vec(x=twist[3], y=twist[4], z=twist[5]),
    )
    twc = t["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=cov.reshape(36))
    return t["geometry_msgs/msg/TwistWithCovarianceStamped"](
        header=_header(stamp_ns, frame_id), twist=twc
    )


def status_message(row: Mapping[str, Any], stamp_ns: int, frame_id: str = FRAME_ID) -> Any:
    """``diagnostic_msgs/msg/DiagnosticArray`` with one status ``mmphase``: level OK when
    the frame has an estimate (status ``ok``), WARN otherwise; ``message`` is the
    estimate's status, ``values`` the row's cells as text (``frame``, ``time_s``,
    ``velocity_mps``, ...; empty for NaN)."""
    t = _types()
    status = str(row.get("status", ""))
    ok = status == "ok" and math.isfinite(_float(row.get("velocity_mps")))
    kv = t["diagnostic_msgs/msg/KeyValue"]
    values = []
    for key, value in row.items():
        if isinstance(value, float | np.floating):
            text = format(float(value), ".10g") if math.isfinite(value) else ""
        elif isinstance(value, bool | np.bool_):
            text = "1" if value else "0"
        else:
            text = str(value)
        values.append(kv(key=str(key), value=text))
    ds = t["diagnostic_msgs/msg/DiagnosticStatus"]
    one = ds(
        level=ds.OK if ok else ds.WARN,
        name="mmphase",
        message=status,
        hardware_id=frame_id,
        values=values,
    )
    return t["diagnostic_msgs/msg/DiagnosticArray"](
        header=_header(stamp_ns, frame_id), status=[one]
    )


def reflector_xyz(range_m: np.ndarray, azimuth_deg: np.ndarray, elevation_deg: np.ndarray):
    """Reflector positions in the REP 103 radar frame, shape ``(k, 3)``, m.

    The estimator's azimuth is positive to the right of the boresight (TI's x-right,
    y-forward frame), so ``y = -r cos(el) sin(az)``; ``x = r cos(el) cos(az)``,
    ``z = r sin(el)``. NaN angles are taken as 0 (on boresight).
    """
    r = np.asarray(range_m, dtype=np.float64)
    az = np.radians(np.nan_to_num(np.asarray(azimuth_deg, dtype=np.float64)))
    el = np.radians(np.nan_to_num(np.asarray(elevation_deg, dtype=np.float64)))
    return np.stack(
        [r * np.cos(el) * np.cos(az), -r * np.cos(el) * np.sin(az), r * np.sin(el)], axis=-1
    )


def _get(item: Any, name: str, default: Any = math.nan) -> Any:
    if isinstance(item, Mapping):
        return item.get(name, default)
    return getattr(item, name, default)


def reflector_points(reflectors: Iterable[Any]) -> np.ndarray:
    """Structured array (:data:`POINT_DTYPE`) of reflectors (``ReflectorEstimate`` objects
    or rows of the reflector table: ``range_m``, ``angle_deg``, ``elevation_deg``,
    ``radial_velocity_mps``, ``snr_db``, ``used``)."""
    items = list(reflectors)
    pts = np.zeros(len(items), dtype=POINT_DTYPE)
    if not items:
        return pts
    rng = np.array([_float(_get(r, "range_m")) for r in items])
    az = np.array([_float(_get(r, "angle_deg")) for r in items])
    el = np.array([_float(_get(r, "elevation_deg")) for r in items])
    xyz = reflector_xyz(rng, az, el)
    pts["x"], pts["y"], pts["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    pts["radial_velocity"] = [_float(_get(r, "radial_velocity_mps")) for r in items]
    pts["snr"] = [_float(_get(r, "snr_db")) for r in items]
    pts["used"] = [bool(_get(r, "used", False)) for r in items]
    return pts


def pointcloud_message(points: np.ndarray, stamp_ns: int, frame_id: str = FRAME_ID) -> Any:
    """``sensor_msgs/msg/PointCloud2`` (unorganised, height 1) of :func:`reflector_points`."""
    t = _types()
    pf = t["sensor_msgs/msg/PointField"]
    pts = np.ascontiguousarray(points, dtype=POINT_DTYPE)
    layout = POINT_DTYPE.fields
    assert layout is not None  # a structured dtype
    fields = [
        pf(name=name, offset=layout[name][1], datatype=dt, count=1)
        for name, dt in (
            ("x", pf.FLOAT32),
            ("y", pf.FLOAT32),
            ("z", pf.FLOAT32),
            ("radial_velocity", pf.FLOAT32),
            ("snr", pf.FLOAT32),
            ("used", pf.UINT8),
        )
    ]
    return t["sensor_msgs/msg/PointCloud2"](
        header=_header(stamp_ns, frame_id),
        height=1,
        width=len(pts),
        fields=fields,
        is_bigendian=False,
        point_step=POINT_DTYPE.itemsize,
        row_step=POINT_DTYPE.itemsize * len(pts),
        data=pts.view(np.uint8).reshape(-1).copy(),
        is_dense=bool(np.all(np.isfinite(pts["x"]))),
    )


def image_message(pixels: np.ndarray, stamp_ns: int, frame_id: str = FRAME_ID) -> Any:
    """``sensor_msgs/msg/Image`` (``mono8``) of a ``(height, width)`` uint8 array."""
    img = np.ascontiguousarray(pixels, dtype=np.uint8)
    if img.ndim != 2:
        raise ValueError("pixels must be 2-D")
    return _types()["sensor_msgs/msg/Image"](
        header=_header(stamp_ns, frame_id),
        height=img.shape[0],
        width=img.shape[1],
        encoding="mono8",
        is_bigendian=0,
        step=img.shape[1],
        data=img.reshape(-1).copy(),
    )


def _pose(position: np.ndarray, quaternion: np.ndarray) -> Any:
    t = _types()
    p, q = np.asarray(position, dtype=np.float64), np.asarray(quaternion, dtype=np.float64)
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
        orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )


def odometry_message(
    stamp_ns: int,
    position: np.ndarray,
    quaternion: np.ndarray,
    pose_covariance: np.ndarray | None = None,
    twist: np.ndarray | None = None,
    twist_cov: np.ndarray | None = None,
    frame_id: str = ODOM_FRAME_ID,
    child_frame_id: str = FRAME_ID,
) -> Any:
    """``nav_msgs/msg/Odometry``: pose of ``child_frame_id`` in ``frame_id``.

    Parameters
    ----------
    stamp_ns : int
    position : ndarray, shape ``(3,)``
        m, in ``frame_id``.
    quaternion : ndarray, shape ``(4,)``
        Orientation ``(x, y, z, w)`` (the ROS and TUM order).
    pose_covariance : ndarray, shape ``(6, 6)``, optional
        Over ``(x, y, z, roll, pitch, yaw)``; default all axes
        :data:`UNOBSERVED_VARIANCE`.
    twist : ndarray, shape ``(6,)``, optional
        ``(vx, vy, vz, wx, wy, wz)`` in ``child_frame_id``; default zero with
        unobserved covariance.
    twist_cov : ndarray, shape ``(6, 6)``, optional
    """
    t = _types()
    pc = (
        np.eye(6) * UNOBSERVED_VARIANCE
        if pose_covariance is None
        else np.asarray(pose_covariance, dtype=np.float64).reshape(6, 6)
    )
    tw = np.zeros(6) if twist is None else np.asarray(twist, dtype=np.float64).reshape(6)
    tc = (
        np.eye(6) * UNOBSERVED_VARIANCE
        if twist_cov is None
        else np.asarray(twist_cov, dtype=np.float64).reshape(6, 6)
    )
    vec = t["geometry_msgs/msg/Vector3"]
    return t["nav_msgs/msg/Odometry"](
        header=_header(stamp_ns, frame_id),
        child_frame_id=child_frame_id,
        pose=t["geometry_msgs/msg/PoseWithCovariance"](
            pose=_pose(position, quaternion), covariance=pc.reshape(36).copy()
        ),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](
                linear=vec(x=tw[0], y=tw[1], z=tw[2]), angular=vec(x=tw[3], y=tw[4], z=tw[5])
            ),
            covariance=tc.reshape(36).copy(),
        ),
    )


def tf_message(
    stamp_ns: int,
    position: np.ndarray,
    quaternion: np.ndarray,
    frame_id: str = ODOM_FRAME_ID,
    child_frame_id: str = FRAME_ID,
) -> Any:
    """``tf2_msgs/msg/TFMessage`` with one transform ``frame_id -> child_frame_id``."""
    t = _types()
    p, q = np.asarray(position, dtype=np.float64), np.asarray(quaternion, dtype=np.float64)
    tr = t["geometry_msgs/msg/Transform"](
        translation=t["geometry_msgs/msg/Vector3"](x=p[0], y=p[1], z=p[2]),
        rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
    )
    ts = t["geometry_msgs/msg/TransformStamped"](
        header=_header(stamp_ns, frame_id), child_frame_id=child_frame_id, transform=tr
    )
    return t["tf2_msgs/msg/TFMessage"](transforms=[ts])
