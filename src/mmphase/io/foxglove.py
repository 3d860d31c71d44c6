"""A live Foxglove view of ``mmphase stream``: estimates, range-Doppler map, reflectors.

:class:`FoxgloveView` serves a Foxglove WebSocket (Foxglove SDK, protocol
``foxglove.sdk.v1``) with these channels:

=========================  =========================================  ==========  ==========
topic                      schema                                     encoding    content
=========================  =========================================  ==========  ==========
``/mmphase/estimate``      ``mmphase.LiveEstimate`` (JSON schema)     json        the live row
``/mmphase/twist``         ``geometry_msgs/msg/TwistWithCovarianceStamped``  cdr  velocity + cov
``/mmphase/status``        ``diagnostic_msgs/msg/DiagnosticArray``    cdr         status
``/mmphase/reflectors``    ``sensor_msgs/msg/PointCloud2``            cdr         reflectors
``/mmphase/range_doppler`` ``sensor_msgs/msg/Image`` (mono8)          cdr         detection map
=========================  =========================================  ==========  ==========

The ROS 2 messages are the very ones ``estimate --out X.mcap`` writes
(:mod:`mmphase.io.ros`), so a Foxglove layout made on a recording works live. The
velocity over time is a Plot panel of ``/mmphase/estimate.velocity_mps`` (or of
``/mmphase/twist.twist.twist.linear.x``). Stamps (header and log time) are the wall clock
when the frame is handed to the view.

Never blocks the receiver: :meth:`FoxgloveView.publish` only appends the frame's results
to a short queue (default 2 frames) and returns; a background thread builds and sends
the messages. When that thread falls behind, the *oldest* waiting frame is dropped
(:attr:`FoxgloveView.dropped`), and the SDK's server drops the oldest messages of a slow
client (its per-client backlog) rather than waiting for it. Radar packets are received
by their own thread (:class:`mmphase.live.loop.LiveStream`) and never wait for the view.
"""

from __future__ import annotations

import collections
import json
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mmphase.errors import StreamError
from mmphase.io import ROS_INSTALL_HINT, ros

__all__ = [
    "DEFAULT_ADDRESS",
    "ESTIMATE_SCHEMA",
    "FoxgloveView",
    "parse_view_address",
    "range_doppler_image",
    "tap_detection_map",
]

DEFAULT_ADDRESS = ("127.0.0.1", 8765)
"""Where ``--foxglove`` serves without an address (Foxglove's default port)."""

ESTIMATE_SCHEMA = {
    "title": "mmphase.LiveEstimate",
    "type": "object",
    "properties": {
        "frame": {"type": "integer"},
        "time_s": {"type": ["number", "null"], "description": "frame start, s"},
        "velocity_mps": {"type": ["number", "null"], "description": "forward speed, m/s"},
        "velocity_std_mps": {"type": ["number", "null"]},
        "n_reflectors": {"type": "integer"},
        "status": {"type": "string"},
        "complete": {"type": "integer"},
        "latency_ms": {"type": ["number", "null"]},
        "missing_bytes": {"type": "integer"},
        "dropped_views": {"type": "integer", "description": "frames the view dropped"},
    },
}
"""JSON schema of ``/mmphase/estimate`` (the live CSV row plus ``dropped_views``)."""


def parse_view_address(text: str | None) -> tuple[str, int]:
    """``HOST:PORT`` (or ``PORT``, or ``HOST``) -> ``(host, port)``; port 0 = any free one.

    Raises
    ------
    StreamError
        A port that is not an integer in ``0..65535`` or an empty host.
    """
    if text is None or text == "":
        return DEFAULT_ADDRESS
    host, sep, port_text = text.rpartition(":")
    if not sep:
        if text.isdigit():
            host, port_text = DEFAULT_ADDRESS[0], text
        else:
            host, port_text = text, str(DEFAULT_ADDRESS[1])
    if not host:
        raise StreamError(f"view address {text!r}: empty host")
    try:
        port = int(port_text)
    except ValueError:
        raise StreamError(f"view address {text!r}: port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise StreamError(f"view address {text!r}: port {port} is not in 0..65535")
    return host, port


def range_doppler_image(rd_map: np.ndarray, dynamic_range_db: float = 40.0) -> np.ndarray:
    """A ``mono8`` picture of a range-Doppler power map.

    Parameters
    ----------
    rd_map : ndarray, shape ``(doppler, range_bin)``
        Power (linear), Doppler bins in FFT order.
    dynamic_range_db : float
        dB below the peak shown as black.

    Returns
    -------
    ndarray of uint8, shape ``(range_bin, doppler)``
        Rows: range, the farthest bin on top (row 0), range bin 0 at the bottom; columns:
        Doppler, zero Doppler in the middle column (``fftshift``); 255 at the peak,
        0 at ``dynamic_range_db`` below it or lower.
    """
    p = np.fft.fftshift(np.asarray(rd_map, dtype=np.float64), axes=0)
    db = 10.0 * np.log10(np.maximum(p, 1e-30))
    top = float(np.max(db)) if db.size else 0.0
    scaled = (db - (top - dynamic_range_db)) / dynamic_range_db
    img = np.clip(np.nan_to_num(scaled, nan=0.0) * 255.0, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img.T[::-1])


def tap_detection_map(estimator: Any, sink: Callable[[np.ndarray], None]) -> None:
    """Make ``estimator`` hand each frame's detection map to ``sink`` (no extra work).

    Wraps the estimator's front-end profile methods (``_front_profile`` and
    ``_front_profile_raw``; the phase estimator's is the ``(doppler, range_bin)``
    range-Doppler power map, a new array per frame) so that their result also goes to
    ``sink``. An estimator without them is left alone.
    """
    for name in ("_front_profile", "_front_profile_raw"):
        method = getattr(estimator, name, None)
        if method is None:
            continue

        def tapped(*args: Any, _method: Callable = method, **kwargs: Any) -> Any:
            out = _method(*args, **kwargs)
            if isinstance(out, np.ndarray) and out.ndim == 2:
                sink(out)
            return out

        setattr(estimator, name, tapped)


def _num(x: Any) -> float | None:
    try:
        f = float(x)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


class FoxgloveView:
    """Serve the live results on a Foxglove WebSocket without ever blocking the caller.

    Parameters
    ----------
    host, port : str, int
        Where to listen (port 0: any free port, see :attr:`port`).
    frame_id : str
        Header frame id of the ROS 2 messages.
    queue_frames : int
        Frames waiting for the view's thread at most; beyond, the oldest is dropped.
    backlog : int
        Messages the server buffers per client at most (the oldest is dropped).

    Raises
    ------
    StreamError
        The Foxglove SDK (or rosbags) is missing, or the port cannot be opened.
    """

    def __init__(
        self,
        host: str = DEFAULT_ADDRESS[0],
        port: int = DEFAULT_ADDRESS[1],
        *,
        frame_id: str = ros.FRAME_ID,
        queue_frames: int = 2,
        backlog: int = 64,
    ) -> None:
        try:
            import foxglove
        except ImportError:
            raise StreamError(
                f"the Foxglove view needs the Foxglove SDK ({ROS_INSTALL_HINT})"
            ) from None
        try:
            ros.typestore()
        except Exception as exc:
            raise StreamError(str(exc)) from None
        if queue_frames < 1:
            raise StreamError(f"queue_frames must be >= 1, got {queue_frames}")
        self.frame_id = frame_id
        self._ctx = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name="mmphase",
                host=host,
                port=port,
                context=self._ctx,
                message_backlog_size=backlog,
            )
        except Exception as exc:  # the SDK raises RuntimeError for a busy port
            raise StreamError(f"Foxglove view {host}:{port}: cannot serve: {exc}") from None
        self.host = host
        self.port = int(self._server.port)
        self._json = foxglove.Channel(
            "/mmphase/estimate",
            message_encoding="json",
            schema=foxglove.Schema(
                name="mmphase.LiveEstimate",
                encoding="jsonschema",
                data=json.dumps(ESTIMATE_SCHEMA).encode(),
            ),
            context=self._ctx,
        )
        self._cdr: dict[str, Any] = {}
        for key in ("twist", "status", "reflectors", "range_doppler"):
            topic, msgtype = ros.TOPICS[key]
            self._cdr[key] = foxglove.Channel(
                topic,
                message_encoding="cdr",
                schema=foxglove.Schema(
                    name=msgtype,
                    encoding="ros2msg",
                    data=ros.message_definition(msgtype).encode(),
                ),
                context=self._ctx,
            )
        self._queue: collections.deque = collections.deque()
        self._limit = int(queue_frames)
        self._cond = threading.Condition()
        self._stop = False
        self.dropped = 0
        self.published = 0
        self.errors = 0
        self._last_map: np.ndarray | None = None
        self._last_estimate: Any = None
        self._thread = threading.Thread(target=self._run, name="foxglove-view", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ the caller's side
    @property
    def address(self) -> tuple[str, int]:
        return self.host, self.port

    def attach(self, estimator: Any, estimate: Callable[[Any], Any]) -> Callable[[Any], Any]:
        """Tap ``estimator``'s detection map and wrap ``estimate`` (``frame ->
        FrameEstimate``) so that the view sees each frame's reflectors; returns the
        wrapped callable (same results)."""

        def keep_map(rd_map: np.ndarray) -> None:
            self._last_map = rd_map

        tap_detection_map(estimator, keep_map)

        def wrapped(frame: Any) -> Any:
            self._last_map = None
            est = estimate(frame)
            self._last_estimate = est
            return est

        return wrapped

    def publish(self, row: Any) -> None:
        """Queue one live row (and the reflectors / map of its frame when
        :meth:`attach` saw them) for the view; returns at once."""
        est, rd_map = self._last_estimate, self._last_map
        frame = getattr(row, "frame", None)
        if est is None or getattr(est, "frame", None) != frame:
            est, rd_map = None, None
        self._last_estimate, self._last_map = None, None
        item = (row, est, rd_map, time.time_ns())
        with self._cond:
            if len(self._queue) >= self._limit:
                self._queue.popleft()
                self.dropped += 1
            self._queue.append(item)
            self._cond.notify()

    def close(self) -> None:
        """Send what is queued (at most 1 s), stop the thread and the server."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        self._thread.join(timeout=1.0)
        if self.published:
            time.sleep(0.2)  # the server sends what the thread logged last
        self._server.stop()

    def __enter__(self) -> FoxgloveView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------ the view's thread
    def _run(self) -> None:
        while True:
            with self._cond:
                while not self._queue and not self._stop:
                    self._cond.wait()
                if not self._queue:
                    return
                item = self._queue.popleft()
            try:
                self._send(*item)
                self.published += 1
            except Exception:  # a view must never take the stream down
                self.errors += 1

    def _send(self, row: Any, est: Any, rd_map: np.ndarray | None, stamp: int) -> None:
        d = row.as_dict() if hasattr(row, "as_dict") else dict(row)
        d["dropped_views"] = self.dropped
        self._json.log(d, log_time=stamp)
        cells = {
            "frame": d.get("frame"),
            "time_s": _num(d.get("time_s")),
            "velocity_mps": _num(d.get("velocity_mps")),
            "velocity_std_mps": _num(d.get("velocity_std_mps")),
            "n_reflectors": d.get("n_reflectors"),
            "status": d.get("status"),
        }
        if est is not None and hasattr(est, "row"):
            cells.update(est.row())  # the vector columns when the estimator has them
        row_nan = {k: (math.nan if v is None else v) for k, v in cells.items()}
        twist = ros.twist_message(row_nan, stamp, self.frame_id)
        if twist is not None:
            self._cdr["twist"].log(ros.serialize(twist), log_time=stamp)
        status = ros.status_message(row_nan, stamp, self.frame_id)
        self._cdr["status"].log(ros.serialize(status), log_time=stamp)
        refl = getattr(est, "reflectors", None) or []
        cloud = ros.pointcloud_message(ros.reflector_points(refl), stamp, self.frame_id)
        self._cdr["reflectors"].log(ros.serialize(cloud), log_time=stamp)
        if rd_map is not None:
            image = ros.image_message(range_doppler_image(rd_map), stamp, self.frame_id)
            self._cdr["range_doppler"].log(ros.serialize(image), log_time=stamp)
