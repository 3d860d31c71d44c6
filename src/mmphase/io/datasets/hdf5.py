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

import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from mmphase.errors import DataError
from mmphase.radar.config import RadarConfig

__all__ = ["PACKET_FIELDS", "PacketFrames", "convert_packets", "read_packets"]

PACKET_FIELDS = ("packet_data", "packet_num", "byte_count", "t")
DATASETS_INSTALL_HINT = "pip install 'mmphase[datasets]'"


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
                    found.append({k: obj[k][()] for k in PACKET_FIELDS})
                elif (
                    isinstance(obj, h5py.Dataset)
                    and obj.dtype.names
                    and set(PACKET_FIELDS) <= set(obj.dtype.names)
                ):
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
    pk = found[0]
    data = np.asarray(pk["packet_data"])
    n = data.shape[0]
    if data.ndim != 2 or data.dtype != np.int16:
        raise DataError(f"{p}: packet_data must be int16 (packets, values), got {data.dtype}")
    if any(np.asarray(pk[k]).shape != (n,) for k in PACKET_FIELDS[1:]):
        raise DataError(f"{p}: packet_num, byte_count and t must have one entry per packet")
    order = np.argsort(pk["packet_num"], kind="stable")
    out = {k: np.asarray(pk[k])[order] for k in PACKET_FIELDS}
    if np.any(np.diff(out["packet_num"].astype(np.int64)) == 0):
        raise DataError(f"{p}: a packet number appears twice")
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
