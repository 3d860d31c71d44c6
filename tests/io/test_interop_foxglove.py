"""The live Foxglove view: a WebSocket client on 127.0.0.1 subscribes (Foxglove WebSocket
protocol) while `mmphase replay` feeds `mmphase stream --foxglove`, and checks the schemas
and values; the view never blocks its caller."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

pytest.importorskip("foxglove")
pytest.importorskip("rosbags")
pytest.importorskip("websockets")

import itertools

from mmphase.errors import StreamError
from mmphase.io import ros
from mmphase.io.foxglove import (
    FoxgloveView,
    parse_view_address,
    range_doppler_image,
)
from mmphase.radar.mount import Mount

N_FRAMES = 8
SUBPROTOCOL = "foxglove.sdk.v1"


def _cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "mmphase", *args]


class _Client:
    """A Foxglove WebSocket client: reads the advertisements, subscribes to every channel,
    then collects ``(topic, log_time, payload)`` in a thread until the server closes."""

    def __init__(self, port: int) -> None:
        from websockets.sync.client import connect

        url = f"ws://127.0.0.1:{port}"
        self.ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10).__enter__()
        self.channels: dict[int, dict] = {}
        deadline = time.monotonic() + 10
        while len(self.channels) < 5 and time.monotonic() < deadline:
            msg = json.loads(self.ws.recv(timeout=5))
            if msg["op"] == "advertise":
                for ch in msg["channels"]:
                    self.channels[ch["id"]] = ch
        subs = [{"id": i + 1, "channelId": cid} for i, cid in enumerate(self.channels)]
        self.topic_of_sub = {s["id"]: self.channels[s["channelId"]]["topic"] for s in subs}
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        self.messages: list[tuple[str, int, bytes]] = []
        self._t = threading.Thread(target=self._collect, daemon=True)
        self._t.start()

    def _collect(self) -> None:
        try:
            for m in self.ws:
                if isinstance(m, bytes) and m[0] == 1:
                    _, sub, log_time = struct.unpack_from("<BIQ", m)
                    self.messages.append((self.topic_of_sub[sub], log_time, m[13:]))
        except Exception:
            return

    def join(self) -> None:
        self._t.join(timeout=10)
        self.ws.close()


def test_parse_view_address():
    assert parse_view_address(None) == ("127.0.0.1", 8765)
    assert parse_view_address("0.0.0.0:9000") == ("0.0.0.0", 9000)
    assert parse_view_address("9001") == ("127.0.0.1", 9001)
    assert parse_view_address("localhost") == ("localhost", 8765)
    for bad in ("h:70000", "h:-1", "h:x", ":80"):
        with pytest.raises(StreamError):
            parse_view_address(bad)


def test_range_doppler_image_orientation():
    rd = np.full((16, 32), 1e-3, dtype=np.float32)
    rd[0, 5] = 10.0  # zero Doppler (FFT order), range bin 5
    rd[3, 20] = 1.0  # 10 dB lower
    img = range_doppler_image(rd, dynamic_range_db=40.0)
    assert img.shape == (32, 16) and img.dtype == np.uint8
    assert img[31 - 5, 8] == 255  # range bin 5 from the bottom, zero Doppler in column 8
    assert img[31 - 20, 8 + 3] == int(255 * 30 / 40)  # 10 dB below the peak of 40 shown
    assert img.min() == 0


def test_publish_never_blocks_and_drops_the_oldest():
    view = FoxgloveView("127.0.0.1", 0, queue_frames=2)
    sent: list[int] = []

    def slow_send(row, est, rd_map, stamp):
        time.sleep(0.2)
        sent.append(row["frame"])

    view._send = slow_send  # a viewer that cannot keep up
    try:
        t0 = time.perf_counter()
        for i in range(100):
            view.publish({"frame": i})
        elapsed = time.perf_counter() - t0
    finally:
        view.close()
    assert elapsed < 0.05  # 100 frames handed over in well under a frame period
    assert view.dropped >= 95
    # the newest frame is never the one dropped; at most the frames queued plus the one
    # the thread had taken were sent
    assert sent[-1] == 99 and len(sent) <= 3 and sent == sorted(sent)


def test_view_twist_carries_the_estimates_full_covariance():
    """The live /mmphase/twist is built from the estimate's row: a diff-drive frame's
    correlations (vx-vy from the fit, vy-wz = 1 from the constraint) are in it."""
    from mmphase.velocity.covariance import motion_covariance
    from mmphase.velocity.motion import diff_drive_map
    from mmphase.velocity.results import FrameEstimate

    est = FrameEstimate(3, 0.3, 0.3, 2e-3, 5, "ok", motion="planar")
    est.velocity_y_mps, est.velocity_y_std_mps = 0.09, 4e-3
    est.yaw_rate_rps, est.yaw_rate_std_rps = 0.3, 4e-3 / 0.3
    cov = np.array([[4e-6, -4.8e-6], [-4.8e-6, 1.6e-5]])  # rho -0.6
    est.twist_covariance = motion_covariance(cov, diff_drive_map(Mount(0.3))[1])
    sent: list[bytes] = []

    class Capture:
        def log(self, data, log_time=None):
            sent.append(bytes(data))

    view = FoxgloveView("127.0.0.1", 0)
    try:
        view._cdr["twist"] = Capture()
        row = {k: est.row()[k] for k in ("frame", "time_s", "velocity_mps", "status")}
        view._send({**row, "velocity_std_mps": 2e-3, "n_reflectors": 5}, est, None, 10**9)
    finally:
        view.close()
    assert len(sent) == 1
    msg = ros.typestore().deserialize_cdr(sent[0], "geometry_msgs/msg/TwistWithCovarianceStamped")
    c = np.asarray(msg.twist.covariance).reshape(6, 6)
    assert np.array_equal(c, c.T)
    assert c[0, 1] == pytest.approx(-4.8e-6, rel=1e-9)
    assert c[1, 5] / np.sqrt(c[1, 1] * c[5, 5]) == pytest.approx(1.0, abs=1e-9)
    assert c[0, 5] / np.sqrt(c[0, 0] * c[5, 5]) == pytest.approx(-0.6, abs=1e-9)
    assert msg.twist.twist.angular.z == pytest.approx(0.3)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from mmphase.sim import get_scenario, simulate
    from mmphase.sim.scenario import replace_config

    out = tmp_path_factory.mktemp("rec")
    scenario = get_scenario("default")
    scenario = replace_config(scenario, scenario.config.replace(loops_per_frame=64))
    simulate(scenario, out, frames=N_FRAMES, seed=4)
    return out


def test_stream_serves_foxglove_view_of_a_replay(recording):
    cfg = recording / "radar.cfg"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    stream = subprocess.Popen(
        _cmd(
            "stream",
            "--config",
            str(cfg),
            "--host",
            "127.0.0.1",
            "--data-port",
            "0",
            "--frames",
            str(N_FRAMES),
            "--queue",
            str(N_FRAMES),  # no frame dropped by a starved estimator on a loaded machine
            "--foxglove",
            "127.0.0.1:0",
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        view_line = stream.stderr.readline().strip()
        while not view_line.startswith("foxglove view on ws://"):
            assert view_line or stream.poll() is None, "stream ended early"
            view_line = stream.stderr.readline().strip()
        view_port = int(view_line.rsplit(":", 1)[1])
        listen = stream.stderr.readline().strip()
        assert listen.startswith("listening on 127.0.0.1:")
        data_port = int(listen.rsplit(":", 1)[1])
        client = _Client(view_port)
        schemas = {c["topic"]: (c["schemaName"], c["encoding"]) for c in client.channels.values()}
        assert schemas == {
            "/mmphase/estimate": ("mmphase.LiveEstimate", "json"),
            "/mmphase/twist": ("geometry_msgs/msg/TwistWithCovarianceStamped", "cdr"),
            "/mmphase/status": ("diagnostic_msgs/msg/DiagnosticArray", "cdr"),
            "/mmphase/reflectors": ("sensor_msgs/msg/PointCloud2", "cdr"),
            "/mmphase/range_doppler": ("sensor_msgs/msg/Image", "cdr"),
        }
        time.sleep(0.5)  # the subscription reaches the server before the first frame
        replay = subprocess.run(
            _cmd("replay", str(recording / "adc_data.bin"), "--config", str(cfg),
                 "--dest", f"127.0.0.1:{data_port}", "--rate", "2"),
            capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert replay.returncode == 0, replay.stderr
        stdout, stderr = stream.communicate(timeout=60)
    finally:
        if stream.poll() is None:
            stream.kill()
            stream.wait()
    assert stream.returncode == 0, stderr
    client.join()
    lines = [json.loads(x) for x in stdout.splitlines()]
    assert [x["frame"] for x in lines] == list(range(N_FRAMES))
    by_topic: dict[str, list] = {}
    for topic, log_time, payload in client.messages:
        by_topic.setdefault(topic, []).append((log_time, payload))
    # the rows the view sent, with the values the stream printed; a frame the view
    # dropped (its thread starved on a loaded machine) is counted in dropped_views
    est = [(t, json.loads(p)) for t, p in by_topic["/mmphase/estimate"]]
    frames = [e["frame"] for _, e in est]
    assert frames == sorted(set(frames)) and frames[-1] == N_FRAMES - 1
    assert len(frames) >= N_FRAMES // 2
    assert est[-1][1]["dropped_views"] == N_FRAMES - len(frames)
    line_at = {}
    for t, got in est:
        line = lines[got["frame"]]
        assert {k: got[k] for k in line} == line
        line_at[t] = line
    store = ros.typestore()
    twists = [
        (t, store.deserialize_cdr(p, "geometry_msgs/msg/TwistWithCovarianceStamped"))
        for t, p in by_topic["/mmphase/twist"]
    ]
    good = [t for t, line in line_at.items() if line["velocity_mps"] is not None]
    assert [t for t, _ in twists] == good and good
    for t, tw in twists:
        line = line_at[t]
        assert tw.header.stamp.sec * 10**9 + tw.header.stamp.nanosec == t
        assert tw.header.frame_id == "radar"
        assert tw.twist.twist.linear.x == pytest.approx(line["velocity_mps"], abs=1e-12)
        assert tw.twist.covariance[0] == pytest.approx(line["velocity_std_mps"] ** 2, rel=1e-9)
        assert tw.twist.covariance[7] == ros.UNOBSERVED_VARIANCE
    # log times: wall clock, increasing
    times = list(line_at)
    assert all(b > a for a, b in itertools.pairwise(times))
    assert abs(times[-1] / 1e9 - time.time()) < 120
    clouds = [
        store.deserialize_cdr(p, "sensor_msgs/msg/PointCloud2")
        for _, p in by_topic["/mmphase/reflectors"]
    ]
    assert len(clouds) == len(frames)
    for cloud, line in zip(clouds, line_at.values(), strict=True):
        pts = np.frombuffer(bytes(cloud.data), dtype=ros.POINT_DTYPE)
        assert int(pts["used"].sum()) == line["n_reflectors"]
        assert np.all(pts["x"] > 0)  # in front of the radar
    images = [
        store.deserialize_cdr(p, "sensor_msgs/msg/Image")
        for _, p in by_topic["/mmphase/range_doppler"]
    ]
    assert len(images) == len(frames)
    img = images[0]
    assert img.encoding == "mono8" and img.step == img.width and img.data.max() == 255
    assert "0 dropped by a slow estimator" in stderr


def test_a_busy_port_is_a_clean_error():
    first = FoxgloveView("127.0.0.1", 0)
    try:
        with pytest.raises(StreamError, match="cannot serve"):
            FoxgloveView("127.0.0.1", first.port)
    finally:
        first.close()
