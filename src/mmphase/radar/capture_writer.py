"""Write raw ADC captures: complex frame cubes -> int16 byte streams.

The inverse of :mod:`mmphase.radar.capture`: :func:`encode_frame` is the exact inverse of
:func:`mmphase.radar.capture.decode_frame` for integer-valued cubes inside the ADC range, and
:func:`write_capture` writes what :func:`mmphase.radar.capture.open_capture` reads: a headerless
file, a mmWave Studio ``_Raw_N.bin`` series split at a byte size, or the packet-header
variant (records ``[u32 sequence][u32 payload length][u48 byte count][payload]``).

Examples
--------
>>> from mmphase.radar.config import example_config
>>> cfg = example_config(num_samples=8, rx_mask=0b11, loops_per_frame=2)  # 2 TX x 2 RX
>>> cube = np.arange(2 * 2 * 2 * 8).reshape(cfg.cube_shape) * (1 + 1j)
>>> from mmphase.radar.capture import decode_frame
>>> bool(np.array_equal(decode_frame(encode_frame(cube, cfg), cfg), cube))
True
"""

from __future__ import annotations

import contextlib
import os
import re
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from mmphase.files import atomic_path
from mmphase.radar.config import LaneLayout, RadarConfig
from mmphase.radar.packets import PAYLOAD_BYTES

_RAW_SERIES = re.compile(r"^(?P<prefix>.*)_Raw_\d+(?P<suffix>\.bin)$", re.IGNORECASE)


def encode_frame(cube: np.ndarray, config: RadarConfig) -> np.ndarray:
    """Encode one frame cube as int16 values in transmit order and LVDS layout.

    Parameters
    ----------
    cube : ndarray, shape ``(loop, tx, rx, sample)``
        Complex (or real) ADC counts, ``tx`` in physical order ``config.tx_indices``.
        Real and imaginary parts are rounded to the nearest integer and clipped to the
        signed ``config.adc_bits`` range; real configs ignore the imaginary part.
    config : RadarConfig

    Returns
    -------
    ndarray of int16, shape ``(config.frame_values,)``
        The frame as it appears in the byte stream (little-endian when written with
        :func:`write_capture`).
    """
    c = np.asarray(cube)
    if c.shape != config.cube_shape:
        raise ValueError(f"cube shape {c.shape} does not match the config {config.cube_shape}")
    half = 1 << (config.adc_bits - 1)

    def counts(part: np.ndarray) -> np.ndarray:
        return np.clip(np.rint(part), -half, half - 1).astype(np.int16)

    # transmit order: chirp slot k carries physical TX tx_order[k] = tx_indices[j]
    order = [config.tx_indices.index(tx) for tx in config.tx_order]
    c = c[:, order]
    re_part = counts(c.real)
    n_loop, n_tx, n_rx, n = config.cube_shape
    if config.is_complex:
        im_part = counts(c.imag) if np.iscomplexobj(c) else np.zeros_like(re_part)
        a, b = (im_part, re_part) if config.iq_swap else (re_part, im_part)
        if config.layout is LaneLayout.TWO_LANE:
            out = np.empty((n_loop, n_tx, n_rx, n // 2, 2, 2), dtype=np.int16)
            out[..., 0, :] = a.reshape(n_loop, n_tx, n_rx, n // 2, 2)
            out[..., 1, :] = b.reshape(n_loop, n_tx, n_rx, n // 2, 2)
        else:
            out = np.empty((n_loop, n_tx, n, 2, n_rx), dtype=np.int16)
            out[..., 0, :] = a.transpose(0, 1, 3, 2)
            out[..., 1, :] = b.transpose(0, 1, 3, 2)
    elif config.layout is LaneLayout.TWO_LANE:
        out = re_part
    else:
        out = re_part.transpose(0, 1, 3, 2)
    return np.ascontiguousarray(out).reshape(-1)


def _frame_bytes(frame: np.ndarray, config: RadarConfig) -> bytes:
    arr = np.asarray(frame)
    if arr.ndim == 1 and arr.dtype.kind in "iu" and arr.dtype.itemsize == 2:
        if arr.size != config.frame_values:
            raise ValueError(f"an int16 frame needs {config.frame_values} values, got {arr.size}")
        values = arr.astype("<i2", copy=False)
    else:
        values = encode_frame(arr, config).astype("<i2", copy=False)
    return values.tobytes()


def packet_records(
    data: bytes, payload_bytes: int = PAYLOAD_BYTES, *, first_sequence: int = 1, byte_count: int = 0
) -> Iterator[bytes]:
    """Cut a byte stream into Studio records ``[u32 seq][u32 length][u48 count][payload]``.

    Parameters
    ----------
    data : bytes
        ADC bytes.
    payload_bytes : int
        Payload of each record; the last may be shorter.
    first_sequence, byte_count : int
        Sequence number and stream offset of the first record.
    """
    seq = first_sequence
    for start in range(0, len(data), payload_bytes):
        chunk = data[start : start + payload_bytes]
        yield (
            seq.to_bytes(4, "little")
            + len(chunk).to_bytes(4, "little")
            + (byte_count + start).to_bytes(6, "little")
            + chunk
        )
        seq += 1


class _Writer:
    """Writes bytes to one file or a split series, each file atomically (``atomic_path``)."""

    def __init__(self, path: Path, split_bytes: int | None) -> None:
        self.path = path
        self.split = split_bytes
        if split_bytes is not None:
            if split_bytes < 1:
                raise ValueError("split_bytes must be positive")
            match = _RAW_SERIES.match(path.name)
            if match:
                self.prefix, self.suffix = match["prefix"], match["suffix"]
            else:
                self.prefix, self.suffix = path.stem, path.suffix or ".bin"
        self.paths: list[Path] = []
        self._file: BinaryIO | None = None
        self._atomic: contextlib.AbstractContextManager[Path] | None = None
        self._written = 0

    def _name(self, index: int) -> Path:
        if self.split is None:
            return self.path
        return self.path.with_name(f"{self.prefix}_Raw_{index}{self.suffix}")

    def _open_next(self) -> None:
        self._finish()
        target = self._name(len(self.paths))
        self.paths.append(target)
        self._atomic = atomic_path(target)
        self._file = open(self._atomic.__enter__(), "wb")  # noqa: SIM115
        self._written = 0

    def _finish(self) -> None:
        if self._file is not None and self._atomic is not None:
            self._file.close()
            self._file = None
            self._atomic.__exit__(None, None, None)  # moves the file into place

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        if self._file is None:
            self._open_next()
        while view:
            if self.split is not None and self._written >= self.split:
                self._open_next()
            room = len(view) if self.split is None else self.split - self._written
            self._file.write(view[:room])  # type: ignore[union-attr]
            self._written += min(room, len(view))
            view = view[room:]

    def close(self) -> list[Path]:
        if self._file is None and not self.paths:
            self._open_next()
        self._finish()
        return self.paths

    def abort(self, exc: BaseException) -> None:
        """Remove the file being written (``exc`` is the reason, not raised here)."""
        if self._file is not None and self._atomic is not None:
            self._file.close()
            self._file = None
            self._atomic.__exit__(type(exc), exc, exc.__traceback__)  # removes it


def write_capture(
    path: str | os.PathLike[str],
    frames: Iterable[np.ndarray],
    config: RadarConfig,
    *,
    split_bytes: int | None = None,
    packet_headers: bool = False,
    payload_bytes: int = PAYLOAD_BYTES,
) -> list[Path]:
    """Write frames as a raw ADC capture that :func:`mmphase.radar.capture.open_capture` reads.

    Parameters
    ----------
    path : path-like
        Output file. With ``split_bytes`` it names the series: ``x_Raw_0.bin`` or
        ``x.bin`` both give ``x_Raw_0.bin``, ``x_Raw_1.bin``, ...
    frames : iterable of ndarray
        Complex cubes ``(loop, tx, rx, sample)`` (encoded with :func:`encode_frame`) or
        1-D int16 arrays of ``config.frame_values`` values (written as they are).
        Consumed one at a time: memory does not grow with the number of frames.
    config : RadarConfig
    split_bytes : int, optional
        Start a new ``_Raw_N.bin`` file every ``split_bytes`` bytes (like Studio's
        ``maxRecFileSize_MB``); frames and records may straddle files.
    packet_headers : bool
        Write records ``[u32 sequence from 1][u32 payload length][u48 byte count]
        [payload]`` (FORMATS.md section 2) instead of bare ADC bytes.
    payload_bytes : int
        Payload per record with ``packet_headers``, bytes.

    Returns
    -------
    list of Path
        The files written, in stream order. Each is written as ``<name>.tmp`` and renamed
        when complete.
    """
    writer = _Writer(Path(path), split_bytes)
    pending = b""
    sequence, offset = 1, 0
    try:
        for frame in frames:
            data = _frame_bytes(frame, config)
            if not packet_headers:
                writer.write(data)
                continue
            pending += data
            whole = len(pending) - len(pending) % payload_bytes
            for record in packet_records(
                pending[:whole], payload_bytes, first_sequence=sequence, byte_count=offset
            ):
                writer.write(record)
                sequence += 1
            offset += whole
            pending = pending[whole:]
        if packet_headers and pending:
            for record in packet_records(
                pending, payload_bytes, first_sequence=sequence, byte_count=offset
            ):
                writer.write(record)
        return writer.close()
    except BaseException as exc:
        writer.abort(exc)
        raise
