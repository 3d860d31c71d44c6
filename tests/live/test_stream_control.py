"""DCA1000 configuration protocol: encoding, the client against the emulator, timeouts."""

from __future__ import annotations

import socket
import time

import pytest

from mmphase.errors import StreamError
from mmphase.live.control import (
    Command,
    DataFormat,
    DCA1000Client,
    FpgaConfig,
    FpgaVersion,
    LvdsMode,
    PacketConfig,
    decode_request,
    decode_response,
    encode_request,
    encode_response,
    parse_address,
)
from mmphase.live.emulator import DCA1000Emulator


def test_request_bytes_match_the_published_example():
    # FORMATS.md: 5a a5 03 00 06 00 01 02 01 02 03 1e aa ee
    assert encode_request(Command.CONFIG_FPGA_GEN, FpgaConfig().payload()) == bytes.fromhex(
        "5aa50300060001020102031eaaee"
    )
    assert encode_request(Command.RECORD_START) == bytes.fromhex("5aa505000000aaee")


def test_packet_config_delay_in_fpga_ticks():
    # 25 us -> 3125 = 25 * 1000 / 8; max packet 1470
    code, payload = decode_request(
        encode_request(Command.CONFIG_PACKET_DATA, PacketConfig(1470, 25).payload())
    )
    assert code == 0x0B
    assert payload == (1470).to_bytes(2, "little") + (3125).to_bytes(2, "little") + bytes(2)
    assert PacketConfig.from_payload(payload) == PacketConfig(1470, 25.0)


def test_version_word():
    word = 3 | 9 << 7
    assert FpgaVersion.from_status(word) == FpgaVersion(3, 9, False)
    assert FpgaVersion(3, 9, True).to_status() == word | 0x4000
    assert decode_response(encode_response(0x0E, word)) == (Command.READ_FPGA_VERSION, word)


def test_eeprom_command_cannot_be_sent():
    assert 0x04 not in {c.value for c in Command}
    with pytest.raises(TypeError):
        encode_request(0x04)  # type: ignore[arg-type]

    class Fake(int):
        name = "CONFIG_EEPROM"

    with pytest.raises((TypeError, StreamError)):
        encode_request(Fake(4))  # type: ignore[arg-type]


def test_fpga_config_for_a_radar(tiny_config):
    cfg = FpgaConfig.for_radar(tiny_config)
    assert cfg.lvds_mode is LvdsMode.TWO_LANE and cfg.data_format is DataFormat.BITS_16
    assert FpgaConfig.from_payload(cfg.payload()) == cfg
    with pytest.raises(StreamError):
        DataFormat.from_bits(10)


def test_parse_address():
    assert parse_address("udp://10.0.0.2:5000", 1) == ("10.0.0.2", 5000)
    assert parse_address("localhost", 4098) == ("localhost", 4098)
    with pytest.raises(StreamError):
        parse_address("h:x", 1)


def test_start_sequence_against_the_emulator():
    with DCA1000Emulator(control=("127.0.0.1", 0), version=FpgaVersion(2, 5)) as emu:
        emu.start()
        with DCA1000Client(emu.address, bind=("127.0.0.1", 0), timeout_s=1.0) as client:
            fpga = FpgaConfig(lvds_mode=LvdsMode.FOUR_LANE, data_format=DataFormat.BITS_12)
            version = client.start(fpga, PacketConfig(delay_us=10))
            client.record_stop()
            client.reset_fpga()
        assert version == FpgaVersion(2, 5)
        assert emu.commands == [0x09, 0x0E, 0x03, 0x0B, 0x05, 0x06, 0x01]
        assert emu.fpga_config == fpga
        assert emu.packet_config == PacketConfig(1470, 10.0)
        assert emu.stopped.is_set()


def test_emulator_refuses_eeprom():
    with DCA1000Emulator(control=("127.0.0.1", 0)) as emu:
        reply = emu.handle(b"\x5a\xa5\x04\x00\x00\x00\xaa\xee")
    assert decode_response(reply) == (0x04, 1)


def test_board_that_never_answers_times_out_with_a_clear_message():
    with DCA1000Emulator(control=("127.0.0.1", 0), answer=False) as emu:
        emu.start()
        with DCA1000Client(emu.address, bind=("127.0.0.1", 0), timeout_s=0.2, retries=1) as c:
            t0 = time.monotonic()
            with pytest.raises(StreamError, match=r"did not answer SYSTEM_CONNECT within 0.2 s"):
                c.connect()
            elapsed = time.monotonic() - t0
        assert 0.35 < elapsed < 1.5  # two attempts of 0.2 s
        assert emu.commands == [0x09, 0x09]


def test_failure_status_and_malformed_answers_raise():
    board = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    board.bind(("127.0.0.1", 0))
    board.settimeout(2)
    try:
        with DCA1000Client(board.getsockname(), bind=("127.0.0.1", 0), timeout_s=1.0) as c:
            import threading

            def answer(reply: bytes, *, error_first: bool = False) -> None:
                _, peer = board.recvfrom(100)
                if error_first:  # an unsolicited SYSTEM_ERROR is skipped
                    board.sendto(encode_response(0x0A, 7), peer)
                board.sendto(reply, peer)

            t = threading.Thread(target=answer, args=(encode_response(0x05, 1),))
            t.start()
            with pytest.raises(StreamError, match="RECORD_START with failure status 1"):
                c.record_start()
            t.join()
            t = threading.Thread(target=answer, args=(b"hello",))
            t.start()
            with pytest.raises(StreamError, match="malformed answer"):
                c.connect()
            t.join()
            t = threading.Thread(
                target=answer, args=(encode_response(0x09, 0),), kwargs={"error_first": True}
            )
            t.start()
            c.connect()
            t.join()
            assert c.system_errors == [7]
    finally:
        board.close()


def test_config_port_in_use_is_a_stream_error():
    with DCA1000Client(("127.0.0.1", 9), bind=("127.0.0.1", 0)) as first:
        port = first.sock.getsockname()[1]
        with pytest.raises(StreamError, match="cannot bind"):
            DCA1000Client(("127.0.0.1", 9), bind=("127.0.0.1", port))


def test_link_rate_of_the_packet_delay():
    from mmphase.live.emulator import link_mbps

    # FORMATS.md: ~0.67 Gb/s at 5 us delay, ~0.31 Gb/s at 25 us
    assert link_mbps(PacketConfig(delay_us=5)) == pytest.approx(673, abs=1)
    assert link_mbps(PacketConfig(delay_us=25)) == pytest.approx(312, abs=1)
