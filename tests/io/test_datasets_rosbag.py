"""Raw ADC from ROS 1 / ROS 2 bags (the ColoRadar DCA1000 driver's data-cube message),
on bags written in the documented message layout by mmphase.io.datasets.writers."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rosbags")

from mmphase.cli import main
from mmphase.errors import DataError
from mmphase.io.datasets.rosbag_adc import read_bag
from mmphase.io.datasets.writers import write_data_cube_bag
from mmphase.io.tables import read_estimates
from mmphase.radar.capture import open_capture
from mmphase.radar.load import load_config

T0 = 1_700_000_000.5


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    from mmphase.sim import SpeedProfile, make_scenario, reflectors_at, simulate

    d = tmp_path_factory.mktemp("rec")
    scene = reflectors_at([1.5, 2.4, 3.3], azimuths_deg=[-20, 10, 25])
    sc = make_scenario("3tx-64loops", scene, speed=SpeedProfile.ramp(0.1, 0.3, 1.0), frames=5)
    simulate(sc, d, seed=2)
    config = load_config(d / "radar.cfg")
    with open_capture(d / "adc_data.bin", config) as cap:
        cubes = [cap.frame(i) for i in range(len(cap))]
    est = d / "est.csv"
    assert main(["estimate", str(d), "-q", "--out", str(est)]) == 0
    return d, config, cubes, read_estimates(est)


@pytest.mark.parametrize("ros_version", [1, 2])
def test_bag_converts_to_the_same_estimates(recording, tmp_path, ros_version):
    _, config, cubes, est = recording
    stamps = T0 + np.arange(len(cubes)) * config.frame_period_s
    bag = tmp_path / ("run.bag" if ros_version == 1 else "run_bag")
    write_data_cube_bag(bag, config, cubes, stamps, ros_version=ros_version)
    got = read_bag(bag)
    assert got.topic == "/dca_node/data_cube" and len(got) == len(cubes)
    assert got.config.tx_order == config.tx_order
    # float32 fields of the message: the waveform to 1e-7
    assert got.config.wavelength_m == pytest.approx(config.wavelength_m, rel=1e-6)
    assert got.config.frame_period_s == pytest.approx(config.frame_period_s, abs=1e-6)
    assert np.allclose(got.stamps_s, stamps, atol=1e-6, rtol=0)
    assert np.array_equal(next(iter(got.cubes())), cubes[0])
    out = tmp_path / "conv"
    assert main(["dataset", "rosbag", str(bag), "--out", str(out), "-q"]) == 0
    e = tmp_path / "e.csv"
    assert main(["estimate", str(out), "-q", "--out", str(e)]) == 0
    v = read_estimates(e)["velocity_mps"]
    assert np.allclose(v, est["velocity_mps"], atol=1e-6, rtol=0)
    times = np.genfromtxt(out / "frame_times.csv", delimiter=",", names=True)
    assert np.allclose(times["unix_time_s"], stamps, atol=1e-6, rtol=0)


def test_bag_errors(recording, tmp_path):
    config, cubes = recording[1:3]
    bag = tmp_path / "x.bag"
    write_data_cube_bag(bag, config, cubes[:2], [T0, T0 + 0.1], topic="/radar/cube")
    with pytest.raises(DataError, match="no raw-ADC data-cube topic /other"):
        read_bag(bag, "/other")
    with pytest.raises(DataError, match="not found"):
        read_bag(tmp_path / "none.bag")
    (tmp_path / "junk.bag").write_bytes(b"not a bag")
    with pytest.raises(DataError, match="not a readable ROS bag"):
        read_bag(tmp_path / "junk.bag")
    assert read_bag(bag).topic == "/radar/cube"
