"""DCA1000 configuration protocol client (host <-> FPGA, UDP port 4096; FORMATS.md section 4).

Request: ``5A A5 | cmd u16 LE | len u16 LE | payload | AA EE``; response (8 bytes):
``5A A5 | cmd u16 | status u16 | AA EE`` (status 0 = success, 1 = failure; for
READ_FPGA_VERSION the status word is the version).

The commands are the members of :class:`Command`. The EEPROM command (0x04, which
rewrites the board's IP/MAC/ports) is deliberately *not* a member and
:func:`encode_request` refuses its code: this module cannot send it.

Examples
--------
>>> encode_request(Command.CONFIG_FPGA_GEN, FpgaConfig().payload()).hex(" ")
'5a a5 03 00 06 00 01 02 01 02 03 1e aa ee'
>>> PacketConfig(delay_us=25).payload().hex(" ")
'be 05 35 0c 00 00'
>>> decode_response(bytes.fromhex("5aa50e00080aaaee"))
(<Command.READ_FPGA_VERSION: 14>, 2568)
>>> FpgaVersion.from_status(2568)
FpgaVersion(major=8, minor=20, playback=False)
"""

from __future__ import annotations

import enum
import select
import socket
import struct
import time
from dataclasses import dataclass

from mmphase.errors import StreamError

DEFAULT_CONFIG_PORT = 4096
"""UDP port of the configuration protocol (both ends)."""

DEFAULT_BOARD_IP = "192.168.33.180"
"""The DCA1000's factory IP address."""

DEFAULT_HOST_IP = "192.168.33.30"
"""The host IP address the DCA1000 sends to (factory setting)."""

HEADER = b"\x5a\xa5"
FOOTER = b"\xaa\xee"
RESPONSE_BYTES = 8

FORBIDDEN_CODES = frozenset({0x04})
"""Command codes this module never sends (0x04 = CONFIG_EEPROM)."""


class Command(enum.IntEnum):
    """Configuration commands that may be sent (CONFIG_EEPROM, 0x04, is left out on purpose)."""

    RESET_FPGA = 0x01
    RESET_AR_DEV = 0x02
    CONFIG_FPGA_GEN = 0x03
    RECORD_START = 0x05
    RECORD_STOP = 0x06
    SYSTEM_CONNECT = 0x09
    SYSTEM_ERROR = 0x0A
    """Sent by the FPGA unasked (an error report); never by the host."""
    CONFIG_PACKET_DATA = 0x0B
    READ_FPGA_VERSION = 0x0E


class Status(enum.IntEnum):
    """Status word of a response (all commands but READ_FPGA_VERSION)."""

    SUCCESS = 0
    FAILURE = 1


class LogMode(enum.IntEnum):
    RAW = 1
    MULTI = 2


class LvdsMode(enum.IntEnum):
    FOUR_LANE = 1
    TWO_LANE = 2


class DataTransfer(enum.IntEnum):
    LVDS_CAPTURE = 1
    PLAYBACK = 2


class DataCapture(enum.IntEnum):
    SD_CARD = 1
    ETHERNET = 2


class DataFormat(enum.IntEnum):
    BITS_12 = 1
    BITS_14 = 2
    BITS_16 = 3

    @classmethod
    def from_bits(cls, bits: int) -> DataFormat:
        """12, 14 or 16 -> the format code."""
        try:
            return {12: cls.BITS_12, 14: cls.BITS_14, 16: cls.BITS_16}[int(bits)]
        except KeyError:
            raise StreamError(
                f"the DCA1000 captures 12, 14 or 16-bit ADC data, not {bits}"
            ) from None


@dataclass(frozen=True)
class FpgaConfig:
    """Payload of CONFIG_FPGA_GEN (0x03): raw LVDS capture to Ethernet by default."""

    log_mode: LogMode = LogMode.RAW
    lvds_mode: LvdsMode = LvdsMode.TWO_LANE
    transfer: DataTransfer = DataTransfer.LVDS_CAPTURE
    capture: DataCapture = DataCapture.ETHERNET
    data_format: DataFormat = DataFormat.BITS_16
    timer: int = 30
    """Timer field (0x1E in every published example)."""

    def payload(self) -> bytes:
        """The 6 payload bytes."""
        if not 0 <= self.timer <= 255:
            raise StreamError(f"FPGA timer must fit in a byte, got {self.timer}")
        return bytes(
            (
                LogMode(self.log_mode),
                LvdsMode(self.lvds_mode),
                DataTransfer(self.transfer),
                DataCapture(self.capture),
                DataFormat(self.data_format),
                self.timer,
            )
        )

    @classmethod
    def from_payload(cls, payload: bytes) -> FpgaConfig:
        """Parse 6 payload bytes (raises ValueError on unknown codes)."""
        if len(payload) != 6:
            raise ValueError(f"CONFIG_FPGA_GEN payload is 6 bytes, got {len(payload)}")
        return cls(
            LogMode(payload[0]),
            LvdsMode(payload[1]),
            DataTransfer(payload[2]),
            DataCapture(payload[3]),
            DataFormat(payload[4]),
            payload[5],
        )

    @classmethod
    def for_radar(cls, config) -> FpgaConfig:  # config: RadarConfig
        """The FPGA set-up that captures ``config``'s LVDS stream to Ethernet."""
        from mmphase.radar.config import LaneLayout

        lanes = LvdsMode.FOUR_LANE if config.layout is LaneLayout.FOUR_LANE else LvdsMode.TWO_LANE
        return cls(lvds_mode=lanes, data_format=DataFormat.from_bits(config.adc_bits))


@dataclass(frozen=True)
class PacketConfig:
    """Payload of CONFIG_PACKET_DATA (0x0B): packet size and inter-packet delay."""

    max_packet_bytes: int = 1470
    delay_us: float = 25.0

    @property
    def delay_code(self) -> int:
        """The delay as the FPGA counts it: delay_us x 1000 / 8 (8-ns ticks)."""
        return round(self.delay_us * 1000 / 8)

    def payload(self) -> bytes:
        """The 6 payload bytes."""
        if not 0 < self.max_packet_bytes <= 0xFFFF:
            raise StreamError(f"packet size must be 1..65535 bytes, got {self.max_packet_bytes}")
        if not 0 <= self.delay_code <= 0xFFFF:
            raise StreamError(f"packet delay {self.delay_us} us is out of range (0..524 us)")
        return struct.pack("<HHH", self.max_packet_bytes, self.delay_code, 0)

    @classmethod
    def from_payload(cls, payload: bytes) -> PacketConfig:
        """Parse 6 payload bytes."""
        if len(payload) != 6:
            raise ValueError(f"CONFIG_PACKET_DATA payload is 6 bytes, got {len(payload)}")
        size, code, _ = struct.unpack("<HHH", payload)
        return cls(size, code * 8 / 1000)


@dataclass(frozen=True)
class FpgaVersion:
    """FPGA version from the READ_FPGA_VERSION status word."""

    major: int
    minor: int
    playback: bool = False
    """Bit 14 of the word: the FPGA runs the playback image."""

    @classmethod
    def from_status(cls, word: int) -> FpgaVersion:
        return cls(word & 0x7F, (word >> 7) & 0x7F, bool(word & 0x4000))

    def to_status(self) -> int:
        return (self.major & 0x7F) | (self.minor & 0x7F) << 7 | (0x4000 if self.playback else 0)

    def __str__(self) -> str:
        return f"{self.major}.{self.minor}" + (" (playback)" if self.playback else "")


def _check_code(code: int) -> None:
    if int(code) in FORBIDDEN_CODES:
        raise StreamError(
            "refusing to send CONFIG_EEPROM (0x04): it rewrites the board's network set-up"
        )


def encode_request(command: Command, payload: bytes = b"") -> bytes:
    """A request datagram for ``command`` (a :class:`Command`)."""
    if not isinstance(command, Command):
        raise TypeError(f"command must be a Command, got {command!r}")
    _check_code(command)
    return HEADER + struct.pack("<HH", command, len(payload)) + bytes(payload) + FOOTER


def decode_request(datagram: bytes) -> tuple[int, bytes]:
    """Parse a request (for the emulator): ``(code, payload)``; ValueError when malformed."""
    if len(datagram) < 8 or datagram[:2] != HEADER or datagram[-2:] != FOOTER:
        raise ValueError("not a DCA1000 request (bad length, header or footer)")
    code, length = struct.unpack_from("<HH", datagram, 2)
    if len(datagram) != 8 + length:
        raise ValueError(f"request length field {length} does not match {len(datagram) - 8}")
    return code, bytes(datagram[6 : 6 + length])


def encode_response(code: int, status: int) -> bytes:
    """A response datagram (for the emulator)."""
    return HEADER + struct.pack("<HH", code, status & 0xFFFF) + FOOTER


def decode_response(datagram: bytes) -> tuple[Command | int, int]:
    """Parse a response: ``(command, status word)``; ValueError when malformed."""
    if len(datagram) != RESPONSE_BYTES or datagram[:2] != HEADER or datagram[-2:] != FOOTER:
        raise ValueError(f"not a DCA1000 response: {bytes(datagram[:16]).hex(' ')}")
    code, status = struct.unpack_from("<HH", datagram, 2)
    try:
        return Command(code), status
    except ValueError:
        return code, status


def parse_address(text: str, default_port: int) -> tuple[str, int]:
    """``"HOST:PORT"`` or ``"HOST"`` -> ``(host, port)``; StreamError when malformed."""
    text = text.strip()
    if text.startswith("udp://"):
        text = text[len("udp://") :]
    host, _, port = text.rpartition(":")
    if not host:
        return text, default_port
    try:
        return host, int(port)
    except ValueError:
        raise StreamError(f"bad address {text!r}: expected HOST:PORT") from None


class DCA1000Client:
    """Talk to a DCA1000 over its configuration protocol.

    Parameters
    ----------
    board : (str, int)
        The board's address, default (192.168.33.180, 4096).
    bind : (str, int)
        Local address to bind, default ("127.0.0.1", 4096): the board answers to port
        4096; a real board needs the host's address on its subnet, ("192.168.33.30", 4096).
        Use port 0 for an ephemeral port (an emulator answers to the sender).
    timeout_s : float
        How long to wait for each answer, s.
    retries : int
        Extra attempts of a command that got no answer.

    Raises
    ------
    StreamError
        When the local port cannot be bound, when the board does not answer within the
        timeout, answers with a failure status or with something that is not a response.

    Examples
    --------
    ``with DCA1000Client() as board: board.start(FpgaConfig(), PacketConfig())``
    """

    def __init__(
        self,
        board: tuple[str, int] = (DEFAULT_BOARD_IP, DEFAULT_CONFIG_PORT),
        *,
        bind: tuple[str, int] = ("127.0.0.1", DEFAULT_CONFIG_PORT),
        timeout_s: float = 1.0,
        retries: int = 1,
    ) -> None:
        self.board = (str(board[0]), int(board[1]))
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.system_errors: list[int] = []
        """Status words of unsolicited SYSTEM_ERROR reports seen while waiting."""
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise StreamError(
                f"cannot bind the DCA1000 config port {bind[0]}:{bind[1]}: "
                f"{exc.strerror or exc} (another DCA1000 tool running?)"
            ) from exc
        self.sock.setblocking(False)

    # ------------------------------------------------------------------ protocol
    def command(self, command: Command, payload: bytes = b"") -> int:
        """Send one command and return the status word of its answer.

        A failure status is *not* raised here (READ_FPGA_VERSION puts the version in it);
        use :meth:`checked` for the commands whose status must be 0.
        """
        request = encode_request(command, payload)
        if command is Command.SYSTEM_ERROR:
            raise StreamError("SYSTEM_ERROR is sent by the board, not by the host")
        self._drain()
        for _attempt in range(self.retries + 1):
            try:
                self.sock.sendto(request, self.board)
            except OSError as exc:
                raise StreamError(
                    f"cannot send {command.name} to the DCA1000 at "
                    f"{self.board[0]}:{self.board[1]}: {exc.strerror or exc}"
                ) from exc
            status = self._await(command)
            if status is not None:
                return status
        raise StreamError(
            f"the DCA1000 at {self.board[0]}:{self.board[1]} did not answer {command.name} "
            f"within {self.timeout_s:g} s ({self.retries + 1} attempts): check the Ethernet "
            f"cable and the board's power, that this host has the IP the board sends to "
            f"({DEFAULT_HOST_IP} by default) and that no firewall blocks UDP "
            f"{DEFAULT_CONFIG_PORT}"
        )

    def checked(self, command: Command, payload: bytes = b"") -> None:
        """Send a command whose answer must be SUCCESS; StreamError otherwise."""
        status = self.command(command, payload)
        if status != Status.SUCCESS:
            raise StreamError(
                f"the DCA1000 at {self.board[0]}:{self.board[1]} answered {command.name} "
                f"with failure status {status}"
            )

    def _drain(self) -> None:
        while True:
            try:
                self.sock.recv(2048)
            except (BlockingIOError, ConnectionRefusedError):
                return

    def _await(self, command: Command) -> int | None:
        deadline = time.monotonic() + self.timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            readable, _, _ = select.select((self.sock,), (), (), left)
            if not readable:
                return None
            try:
                data, _ = self.sock.recvfrom(2048)
            except BlockingIOError:
                continue
            except ConnectionRefusedError:  # ICMP port unreachable from a loopback peer
                continue
            try:
                code, status = decode_response(data)
            except ValueError as exc:
                raise StreamError(
                    f"the DCA1000 at {self.board[0]}:{self.board[1]} sent a malformed answer "
                    f"to {command.name}: {exc}"
                ) from None
            if code == Command.SYSTEM_ERROR:
                self.system_errors.append(status)
                continue
            if code != command:
                continue  # a late answer to an earlier command
            return status

    # ------------------------------------------------------------------ commands
    def connect(self) -> None:
        """SYSTEM_CONNECT: check the board is alive."""
        self.checked(Command.SYSTEM_CONNECT)

    def read_fpga_version(self) -> FpgaVersion:
        """READ_FPGA_VERSION."""
        return FpgaVersion.from_status(self.command(Command.READ_FPGA_VERSION))

    def configure_fpga(self, config: FpgaConfig) -> None:
        """CONFIG_FPGA_GEN."""
        self.checked(Command.CONFIG_FPGA_GEN, config.payload())

    def configure_packets(self, config: PacketConfig) -> None:
        """CONFIG_PACKET_DATA."""
        self.checked(Command.CONFIG_PACKET_DATA, config.payload())

    def record_start(self) -> None:
        """RECORD_START: the FPGA starts sending raw data (sequence numbers from 1)."""
        self.checked(Command.RECORD_START)

    def record_stop(self) -> None:
        """RECORD_STOP."""
        self.checked(Command.RECORD_STOP)

    def reset_fpga(self) -> None:
        """RESET_FPGA."""
        self.checked(Command.RESET_FPGA)

    def reset_radar(self) -> None:
        """RESET_AR_DEV: reset the radar device through the FPGA."""
        self.checked(Command.RESET_AR_DEV)

    def start(self, fpga: FpgaConfig, packets: PacketConfig) -> FpgaVersion:
        """The whole start sequence: connect, version, configure, RECORD_START."""
        self.connect()
        version = self.read_fpga_version()
        self.configure_fpga(fpga)
        self.configure_packets(packets)
        self.record_start()
        return version

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> DCA1000Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
