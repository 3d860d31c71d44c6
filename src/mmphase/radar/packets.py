"""DCA1000 packets: the raw-data datagrams (parse and build) and the record header.

The facts of the DCA1000 packet format live here; :mod:`mmphase.radar.capture` (files
recorded with packet headers) and :mod:`mmphase.live` (the UDP stream) import them.

A datagram from the DCA1000 FPGA to the host data port (4098) is::

    bytes 0-3   u32 LE  sequence number (1 for the first packet after RECORD_START)
    bytes 4-9   u48 LE  byte count: ADC bytes sent *before* this packet
    bytes 10..          payload, normally 1456 bytes (datagram 1466); the last may be shorter

The payload belongs at absolute stream offset ``byte count``; frame ``k`` occupies
offsets ``[k * frame_bytes, (k + 1) * frame_bytes)``, so a payload may straddle two frames.

Examples
--------
>>> d = build_datagram(1, 0, b"\\x01\\x00" * 4)
>>> len(d), parse_header(d)
(18, (1, 0))
>>> [(s, c, len(p)) for s, c, p in packetize(bytes(3000))]
[(1, 0, 1456), (2, 1456, 1456), (3, 2912, 88)]
"""

from __future__ import annotations

import struct
from collections.abc import Iterator

HEADER_BYTES = 10
"""Bytes of the sequence number + byte count header."""

PAYLOAD_BYTES = 1456
"""Payload of a full data packet (the FPGA's packet size 1470 minus UDP/IP framing)."""

DATAGRAM_BYTES = HEADER_BYTES + PAYLOAD_BYTES
"""Size of a full data datagram, 1466 bytes."""

MAX_BYTE_COUNT = (1 << 48) - 1
"""Largest value of the u48 byte-count field."""

RECORD_HEADER_BYTES = 14
"""Bytes of the header before each record of a mmWave Studio capture recorded with packet
headers (FORMATS.md section 2): u32 sequence, u32 payload length, u48 byte count."""

_HEADER = struct.Struct("<IIH")  # seq, byte count low 32 bits, byte count high 16 bits


def parse_header(datagram: bytes | bytearray | memoryview) -> tuple[int, int]:
    """Sequence number and byte count of a datagram.

    Parameters
    ----------
    datagram : bytes-like
        At least :data:`HEADER_BYTES` bytes.

    Returns
    -------
    seq : int
        Sequence number (u32).
    byte_count : int
        ADC bytes sent before this packet (u48), i.e. the payload's stream offset.
    """
    seq, low, high = _HEADER.unpack_from(datagram, 0)
    return seq, low | high << 32


def pack_header(into: bytearray | memoryview, seq: int, byte_count: int) -> None:
    """Write the 10-byte header at the start of ``into`` (no allocation)."""
    _HEADER.pack_into(into, 0, seq & 0xFFFFFFFF, byte_count & 0xFFFFFFFF, byte_count >> 32)


def build_datagram(seq: int, byte_count: int, payload: bytes | bytearray | memoryview) -> bytes:
    """One raw-data datagram: header + payload.

    Parameters
    ----------
    seq : int
        Sequence number, 0 <= seq < 2**32.
    byte_count : int
        Stream offset of the payload, 0 <= byte_count < 2**48.
    payload : bytes-like
        ADC bytes (normally 1456).
    """
    if not 0 <= seq <= 0xFFFFFFFF:
        raise ValueError(f"sequence number {seq} does not fit in u32")
    if not 0 <= byte_count <= MAX_BYTE_COUNT:
        raise ValueError(f"byte count {byte_count} does not fit in u48")
    out = bytearray(HEADER_BYTES + len(payload))
    pack_header(out, seq, byte_count)
    out[HEADER_BYTES:] = payload
    return bytes(out)


def packetize(
    stream: bytes | bytearray | memoryview,
    *,
    first_seq: int = 1,
    first_byte_count: int = 0,
    payload_bytes: int = PAYLOAD_BYTES,
) -> Iterator[tuple[int, int, memoryview]]:
    """Cut a byte stream into ``(seq, byte_count, payload)`` as the FPGA does.

    Payloads are ``payload_bytes`` long and ignore frame boundaries; the last one may be
    shorter. ``payload`` is a view into ``stream`` (no copy).
    """
    view = memoryview(stream).cast("B")
    seq = first_seq
    for start in range(0, len(view), payload_bytes):
        yield seq, first_byte_count + start, view[start : start + payload_bytes]
        seq += 1
