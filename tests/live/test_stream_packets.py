"""DCA1000 raw-data datagrams (FORMATS.md section 3): header layout and packetizing."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mmphase.radar.packets import (
    DATAGRAM_BYTES,
    HEADER_BYTES,
    MAX_BYTE_COUNT,
    PAYLOAD_BYTES,
    build_datagram,
    pack_header,
    packetize,
    parse_header,
)


def test_header_layout_matches_formats_md():
    # bytes 0-3 u32 LE sequence, bytes 4-9 u48 LE byte count
    d = build_datagram(0x01020304, 0x0A0B0C0D0E0F, b"\x11\x22")
    assert d[:4] == bytes([4, 3, 2, 1])
    assert d[4:10] == bytes([0x0F, 0x0E, 0x0D, 0x0C, 0x0B, 0x0A])
    assert d[10:] == b"\x11\x22"
    assert (HEADER_BYTES, PAYLOAD_BYTES, DATAGRAM_BYTES) == (10, 1456, 1466)


@given(st.integers(0, 2**32 - 1), st.integers(0, MAX_BYTE_COUNT))
def test_header_round_trip(seq, count):
    buf = bytearray(HEADER_BYTES)
    pack_header(buf, seq, count)
    assert parse_header(buf) == (seq, count)
    # the same bytes by an independent route
    assert bytes(buf) == struct.pack("<I", seq) + count.to_bytes(6, "little")


def test_build_rejects_out_of_range():
    with pytest.raises(ValueError):
        build_datagram(2**32, 0, b"")
    with pytest.raises(ValueError):
        build_datagram(1, 2**48, b"")


@given(st.integers(0, 10_000), st.integers(1, 3000))
def test_packetize_covers_the_stream_in_order(n, payload):
    data = bytes(i % 251 for i in range(n))
    packets = list(packetize(data, payload_bytes=payload))
    assert [p[0] for p in packets] == list(range(1, len(packets) + 1))
    assert b"".join(bytes(p[2]) for p in packets) == data
    for _seq, count, chunk in packets[:-1]:
        assert len(chunk) == payload
        assert data[count : count + payload] == bytes(chunk)
    assert len(packets) == -(-n // payload)
