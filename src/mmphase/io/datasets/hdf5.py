"""DCA1000 packets recorded to HDF5 by the DART / rover tooling, read with ``h5py``.

Source [D]: the DART repository's radar processing (``AWR1843BoostDataset`` in its
``process`` package), which reads the packet file its collection script writes. Facts
taken from it:

- four arrays, one entry per received UDP packet: ``packet_data`` (int16, shape
  ``(packets, P)``: the packet's payload, P values), ``packet_num`` (the DCA1000 packet
  sequence number; a gap is a lost packet), ``byte_count`` (the DCA1000 byte count: the
  payload's offset in the stream, bytes) and ``t`` (the receive time, s);
- the payloads, placed by ``packet_num``, form the DCA1000 raw stream; frames start at
  the first multiple of the frame size at or after ``byte_count[0]``;
- a frame's time is the ``t`` of the packet holding its first sample.

Unverified: where the arrays sit in the file (DART's older scripts read a PyTables table
``/scan/packet`` with these columns, its newer code plain datasets), so they are looked
for as datasets of one group or as the fields of one compound dataset anywhere in the
file; that ``t`` is Unix time; and the trajectory file's layout, which is not read
(give ``mmphase truth`` a TUM or CSV trajectory instead). The radar configuration is not
in the packet file: the conversion needs the config the capture was made with. Frames
missing packets are zero-filled (DART drops them) and listed in ``dataset.json``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from mmphase.errors import DataError
from mmphase.radar.config import RadarConfig

__all__ = ["PACKET_FIELDS", "PacketFrames", "convert_packets", "read_packets"]

PACKET_FIELDS = ("packet_data", "packet_num", "byte_count", "t")
DATASETS_INSTALL_HINT = "pip install 'mmphase[datasets]'"

MAX_EXPANSION = 64
"""A compressed dataset may declare at most this many times the bytes it stores (int16 ADC
data compresses 2-4x); an uncompressed one no more than it stores (+ :data:`SLACK_BYTES`)."""

SLACK_BYTES = 1 << 20
"""Declared bytes allowed beyond the stored ones (headers, a partial chunk)."""

MAX_GAP_RATIO = 2
"""Packets missing inside the ``packet_num`` range (zero-filled) may be at most this many
times the packets present; more is refused."""

_KINDS = {"packet_data": "i", "packet_num": "iu", "byte_count": "iu", "t": "fiu"}
_INT64_MAX = np.iinfo(np.int64).max


def check_declared(ds: Any, name: str, source: str) -> None:
    """Refuse a dataset that declares far more bytes than the file stores for it.

    An HDF5 file of a few kB can declare a (1.5e6, 728) dataset that holds nothing (read as
    fill values) or a chunked one whose chunks are absent; reading it would allocate the
    declared size. Checked before any data is read.
    """
    if ds.shape is None or ds.shape == ():
        raise DataError(f"{source}: {name} is a scalar; expected one entry per packet")
    declared = math.prod(int(n) for n in ds.shape) * ds.dtype.itemsize
    stored = ds.id.get_storage_size()
    filtered = ds.id.get_create_plist().get_nfilters() > 0
    limit = stored * (MAX_EXPANSION if filtered else 1) + SLACK_BYTES
    if declared > limit:
        raise DataError(
            f"{source}: {name} declares {declared} bytes but the file stores {stored} for "
            "it; refused (a damaged or forged file)"
        )
    memory = memory_bytes()
    if declared > memory // 2:
        raise DataError(
            f"{source}: {name} would take {declared >> 20} MiB of memory, more than half of "
            f"this machine's {memory >> 20} MiB; refused"
        )


def memory_bytes() -> int:
    """Physical memory of this machine, bytes (2**62 where the OS does not say)."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return 1 << 62


def _h5py():
    try:
        import h5py
    except ImportError:
        raise DataError(f"reading HDF5 needs h5py ({DATASETS_INSTALL_HINT})") from None
    return h5py


def read_packets(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The packet arrays of a DART HDF5 packet file, sorted by ``packet_num``.

    Raises
    ------
    DataError
        Not HDF5, no group or compound dataset with :data:`PACKET_FIELDS`, arrays of
        different lengths, repeated packet numbers.
    """
    h5py = _h5py()
    p = Path(path)
    if not p.is_file():
        raise DataError(f"{p}: not found")
    found: list[dict[str, np.ndarray]] = []
    try:
        with h5py.File(p, "r") as f:

            def visit(name: str, obj) -> None:
                if isinstance(obj, h5py.Group) and all(
                    isinstance(obj.get(k), h5py.Dataset) for k in PACKET_FIELDS
                ):
                    for k in PACKET_FIELDS:
                        check_declared(obj[k], f"{obj.name}/{k}".replace("//", "/"), str(p))
                    found.append({k: obj[k][()] for k in PACKET_FIELDS})
                elif (
                    isinstance(obj, h5py.Dataset)
                    and obj.dtype.names
                    and set(PACKET_FIELDS) <= set(obj.dtype.names)
                ):
                    check_declared(obj, obj.name, str(p))
                    data = obj[()]
                    found.append({k: data[k] for k in PACKET_FIELDS})

            visit("/", f)
            f.visititems(visit)
    except OSError as exc:
        raise DataError(f"{p}: not a readable HDF5 file ({exc})") from None
    if not found:
        raise DataError(f"{p}: no packet arrays ({', '.join(PACKET_FIELDS)})")
    if len(found) > 1:
        raise DataError(f"{p}: {len(found)} sets of packet arrays; expected one")
    return check_packets({k: np.asarray(v) for k, v in found[0].items()}, str(p))


def check_packets(pk: dict[str, np.ndarray], source: str) -> dict[str, np.ndarray]:
    """The packet arrays checked and sorted by ``packet_num``.

    Raises
    ------
    DataError
        Wrong shapes or types, a packet number beyond int64, a negative byte count, a
        repeated packet number, or more missing packets than :data:`MAX_GAP_RATIO` times
        the packets present.
    """
    data = pk["packet_data"]
    if data.ndim != 2 or data.dtype != np.int16:
        raise DataError(
            f"{source}: packet_data must be int16 (packets, values), got {data.dtype} of "
            f"shape {data.shape}"
        )
    n = data.shape[0]
    if any(pk[k].shape != (n,) for k in PACKET_FIELDS[1:]):
        raise DataError(f"{source}: packet_num, byte_count and t must have one entry per packet")
    for k, kinds in _KINDS.items():
        if pk[k].dtype.kind not in kinds:
            raise DataError(f"{source}: {k} has type {pk[k].dtype}; expected a number type")
    if n == 0:
        raise DataError(f"{source}: no packets")
    num, count = pk["packet_num"], pk["byte_count"]
    if num.dtype.kind == "u" and int(num.max()) > _INT64_MAX:
        raise DataError(f"{source}: packet_num {int(num.max())} is beyond int64; refused")
    if (count.dtype.kind == "u" and int(count.max()) > _INT64_MAX) or int(count.min()) < 0:
        raise DataError(f"{source}: byte_count holds a negative or wrapped value; refused")
    order = np.argsort(num, kind="stable")
    out = {k: pk[k][order] for k in PACKET_FIELDS}
    out["packet_num"] = out["packet_num"].astype(np.int64)
    if np.any(np.diff(out["packet_num"]) == 0):
        raise DataError(f"{source}: a packet number appears twice")
    span = int(out["packet_num"][-1]) - int(out["packet_num"][0]) + 1
    if span - n > MAX_GAP_RATIO * n:
        raise DataError(
            f"{source}: packet numbers {int(out['packet_num'][0])}..{int(out['packet_num'][-1])}"
            f" span {span} packets but {n} are present; the {span - n} missing would be "
            f"zero-filled (more than {MAX_GAP_RATIO}x the data); refused"
        )
    return out


class PacketFrames:
    """Frames of a packet recording: the stream rebuilt, holes zero-filled.

    Parameters
    ----------
    packets : dict
        From :func:`read_packets`.
    config : RadarConfig
        Gives the frame size.
    """

    def __init__(self, packets: dict[str, np.ndarray], config: RadarConfig) -> None:
        num = packets["packet_num"].astype(np.int64)
        size = packets["packet_data"].shape[1]  # int16 values per packet
        self.config = config
        first_byte = int(packets["byte_count"][0])
        frame_values = config.frame_values
        n_packets = int(num[-1] - num[0] + 1)
        stream = np.zeros(n_packets * size, dtype=np.int16)
        have = np.zeros(n_packets * size, dtype=bool)
        slot = num - num[0]
        stream.reshape(n_packets, size)[slot] = packets["packet_data"]
        have.reshape(n_packets, size)[slot] = True
        # frames start at the first frame boundary at or after the first packet
        start_value = (-(first_byte // 2)) % frame_values
        self.n_frames = max((stream.size - start_value) // frame_values, 0)
        end = start_value + self.n_frames * frame_values
        self._frames = stream[start_value:end].reshape(self.n_frames, frame_values)
        complete = have[start_value:end].reshape(self.n_frames, frame_values).all(axis=1)
        self.incomplete = [int(i) for i in np.flatnonzero(~complete)]
        times = np.full(n_packets, np.nan)
        times[slot] = packets["t"]
        first_packet = (start_value + np.arange(self.n_frames) * frame_values) // size
        self.stamps_s = times[first_packet]
        if self.n_frames and np.any(np.isnan(self.stamps_s)):
            # a frame whose first packet was lost: the time of its next received packet
            for i in np.flatnonzero(np.isnan(self.stamps_s)):
                later = times[first_packet[i] :]
                got = later[~np.isnan(later)]
                self.stamps_s[i] = got[0] if got.size else np.nan

    def __len__(self) -> int:
        return self.n_frames

    def frames(self) -> Iterator[np.ndarray]:
        """Each frame's int16 values in stream order."""
        yield from self._frames


def convert_packets(
    path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    config: RadarConfig,
) -> Path:
    """Convert a DART HDF5 packet file into a mmphase recording directory."""
    from mmphase.io.datasets.recording import check_output_dir, write_recording

    out = check_output_dir(out_dir, [Path(path)])
    frames = PacketFrames(read_packets(path), config)
    if not len(frames):
        raise DataError(f"{path}: no whole frame of {config.frame_bytes} bytes in the packets")
    stamps = frames.stamps_s
    if np.any(~np.isfinite(stamps)) or np.any(np.diff(stamps) < 0):
        raise DataError(f"{path}: frame times are missing or go backwards")
    cfg = config.replace(num_frames=len(frames))
    info = {
        "dataset": "dart-hdf5",
        "packets": str(path),
        "frames": len(frames),
        "incomplete_frames": frames.incomplete,
    }
    return write_recording(out, cfg, frames.frames(), stamps, info=info)
