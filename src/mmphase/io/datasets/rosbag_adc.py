"""Raw ADC frames from ROS 1 / ROS 2 bags of a DCA1000 ROS driver, read with ``rosbags``.

Supported: the raw-ADC "data cube" message of the driver the ColoRadar dataset was
recorded with (topic ``/dca_node/data_cube`` in its bags), whose definition the dataset's
tools quote [M]::

    Header header
    uint8 num_rx
    uint8 num_tx
    int8[] tx_order
    uint32 num_adc_samples_per_chirp
    uint32 num_chirps_per_frame
    uint32 adc_sample_frequency # in Hz
    float32 start_frequency # in Hz
    float32 idle_time # in seconds
    float32 adc_start_time # in seconds
    float32 ramp_end_time # in seconds
    float32 frequency_slope # in Hz/s
    int16[] samples

The message's type name is not part of the quote, so a topic is recognised by its fields
(whatever the package is called); ``rosbags`` takes the definition from the bag itself.

Unverified (no bag at hand): that ``samples`` holds one frame in the layout of
ColoRadar's ``frame_<i>.bin`` (I then Q, C order ``(tx, rx, chirp, sample)``, which
``bag_to_dataset_fmt.py`` wrote from these messages), that ``tx_order`` lists the physical
TX (0-based) of each chirp slot, and that ``header.stamp`` is the frame's start. Not
supported: drivers whose messages leave the sample layout unstated (e.g. a bare
``std_msgs/Int16MultiArray`` without dimension labels).
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.errors import DataError
from mmphase.io import ROS_INSTALL_HINT
from mmphase.radar.config import RadarConfig

__all__ = ["DATA_CUBE_FIELDS", "DATA_CUBE_MSG", "BagAdc", "convert_bag", "read_bag"]

DATA_CUBE_MSG = """\
std_msgs/Header header
uint8 num_rx
uint8 num_tx
int8[] tx_order
uint32 num_adc_samples_per_chirp
uint32 num_chirps_per_frame
uint32 adc_sample_frequency
float32 start_frequency
float32 idle_time
float32 adc_start_time
float32 ramp_end_time
float32 frequency_slope
int16[] samples
"""
"""The data-cube definition [M] (comments dropped, ``Header`` spelled in full)."""

DATA_CUBE_FIELDS = (
    "num_rx",
    "num_tx",
    "tx_order",
    "num_adc_samples_per_chirp",
    "num_chirps_per_frame",
    "adc_sample_frequency",
    "start_frequency",
    "idle_time",
    "adc_start_time",
    "ramp_end_time",
    "frequency_slope",
    "samples",
)


@dataclass
class BagAdc:
    """The raw-ADC topic of a bag.

    Attributes
    ----------
    path : Path
    topic : str
    msgtype : str
    config : RadarConfig
        From the first message (2-lane complex 16-bit; the frame period from the stamps).
    stamps_s : ndarray, shape ``(frames,)``
        ``header.stamp`` of each message, s.
    """

    path: Path
    topic: str
    msgtype: str
    config: RadarConfig
    stamps_s: np.ndarray

    def __len__(self) -> int:
        return self.stamps_s.size

    def cubes(self) -> Iterator[np.ndarray]:
        """Frame cubes ``(loop, tx, rx, sample)`` complex64 (``tx`` ascending physical)."""
        with _reader(self.path) as reader:
            conns = [c for c in reader.connections if c.topic == self.topic]
            where = f"{self.path}:{self.topic}"
            for msg in _messages(reader, conns, where):
                yield _cube_of(msg, self.config, where)


@contextlib.contextmanager
def _reader(path: Path) -> Iterator[Any]:
    """An open ``rosbags`` AnyReader of ``path``; unreadable bags raise DataError."""
    try:
        from rosbags.highlevel import AnyReader
    except ImportError:
        raise DataError(f"reading bags needs rosbags ({ROS_INSTALL_HINT})") from None
    try:
        reader = AnyReader([path])  # refuses an unknown suffix here already
        reader.open()
    except Exception as exc:  # rosbags raises its own errors for unreadable bags
        raise DataError(f"{path}: not a readable ROS bag ({exc})") from None
    try:
        yield reader
    finally:
        reader.close()


def _messages(reader: Any, conns: list[Any], where: str) -> Iterator[Any]:
    """The decoded messages of ``conns``; a message that cannot be read or decoded (a
    sequence longer than the message, a damaged chunk) is a DataError naming it."""
    items = iter(reader.messages(connections=conns))
    k = 0
    while True:
        try:
            conn, _, raw = next(items)
            msg = reader.deserialize(raw, conn.msgtype)
        except StopIteration:
            return
        except Exception as exc:  # rosbags raises its own errors for damaged data
            raise DataError(f"{where}: message {k} cannot be decoded ({exc})") from None
        yield msg
        k += 1


def _fields_of(reader, conn) -> set[str]:
    try:
        fields = reader.typestore.fielddefs[conn.msgtype][1]
    except (KeyError, IndexError, AttributeError):
        return set()
    return {f[0] for f in fields}


def _cube_of(msg, config: RadarConfig, where: str) -> np.ndarray:
    shape = (config.n_tx, config.n_rx, config.loops_per_frame, config.num_samples)
    samples = np.asarray(msg.samples, dtype=np.int16)
    if samples.size != 2 * math.prod(shape):
        raise DataError(
            f"{where}: {samples.size} samples in a message, expected 2 x "
            f"{' x '.join(map(str, shape))}"
        )
    iq = (samples[0::2] + 1j * samples[1::2]).astype(np.complex64).reshape(shape)
    order = [list(config.tx_order).index(t) for t in config.tx_indices]
    return np.ascontiguousarray(iq[order].transpose(2, 0, 1, 3))


def read_bag(path: str | os.PathLike[str], topic: str | None = None) -> BagAdc:
    """Find the raw-ADC topic of a bag (ROS 1 ``.bag``, rosbag2 directory or ``.mcap``).

    Parameters
    ----------
    path : path-like
    topic : str, optional
        The topic; default the one topic whose message has the data-cube fields.

    Raises
    ------
    DataError
        No (or several, without ``topic``) data-cube topics, inconsistent messages,
        stamps that do not increase.
    """
    p = Path(path)
    if not p.exists():
        raise DataError(f"{p}: not found")
    with _reader(p) as reader:
        cubes = [c for c in reader.connections if set(DATA_CUBE_FIELDS) <= _fields_of(reader, c)]
        if topic is not None:
            cubes = [c for c in cubes if c.topic == topic]
        topics = sorted({c.topic for c in cubes})
        if not topics:
            all_topics = sorted({c.topic for c in reader.connections})
            raise DataError(
                f"{p}: no raw-ADC data-cube topic{'' if topic is None else f' {topic}'} "
                f"(topics: {', '.join(all_topics) or 'none'})"
            )
        if len(topics) > 1:
            several = ", ".join(topics)
            raise DataError(f"{p}: several data-cube topics ({several}); name one as topic")
        conns = [c for c in cubes if c.topic == topics[0]]
        stamps, first = [], None
        for msg in _messages(reader, conns, f"{p}:{topics[0]}"):
            stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            if first is None:
                first = msg
    if first is None:
        raise DataError(f"{p}: {topics[0]} has no messages")
    t = np.asarray(stamps)
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise DataError(f"{p}: {topics[0]} stamps do not increase")
    order = [int(x) for x in np.asarray(first.tx_order).reshape(-1)]
    if (
        len(order) != int(first.num_tx)
        or sorted(order) != sorted(set(order))
        or not all(0 <= x < 3 for x in order)
    ):
        raise DataError(f"{p}: tx_order {order} is not {first.num_tx} distinct TX in 0..2")
    period = float(np.median(np.diff(t))) if t.size > 1 else 0.1
    config = RadarConfig(
        start_freq_hz=float(first.start_frequency),
        idle_time_s=float(first.idle_time),
        adc_start_time_s=float(first.adc_start_time),
        ramp_end_time_s=float(first.ramp_end_time),
        slope_hz_per_s=float(first.frequency_slope),
        num_samples=int(first.num_adc_samples_per_chirp),
        sample_rate_hz=float(first.adc_sample_frequency),
        rx_mask=(1 << int(first.num_rx)) - 1,
        chirp_tx_masks=tuple(1 << x for x in order),
        loops_per_frame=int(first.num_chirps_per_frame),
        num_frames=int(t.size),
        frame_period_s=round(period, 6),
        source=f"{p}:{topics[0]}",
    )
    config.check_device_limits()
    return BagAdc(p, topics[0], conns[0].msgtype, config, t)


def convert_bag(
    path: str | os.PathLike[str], out_dir: str | os.PathLike[str], topic: str | None = None
) -> Path:
    """Convert a bag's raw-ADC topic into a mmphase recording directory."""
    from mmphase.io.datasets.recording import check_output_dir, write_recording

    out = check_output_dir(out_dir, [Path(path)])
    bag = read_bag(path, topic)
    info = {
        "dataset": "rosbag-adc",
        "bag": str(bag.path),
        "topic": bag.topic,
        "msgtype": bag.msgtype,
        "frames": len(bag),
        "frame_period_s": bag.config.frame_period_s,
    }
    return write_recording(out, bag.config, bag.cubes(), bag.stamps_s, info=info)
