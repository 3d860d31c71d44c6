"""A DCA1000 emulator: replay a recording as the board streams it, and answer its protocol.

:class:`StreamSender` cuts the recording's byte stream into raw-data datagrams exactly as
the FPGA does (sequence numbers from 1, u48 byte counts, 1456-byte payloads that ignore
frame boundaries, a shorter last one) and sends them over UDP, paced like the radar: the
bytes of frame ``f`` are produced evenly over its active chirp time starting at
``f x frame_period``, and a packet leaves when its last byte exists. ``rate`` scales the
clock (2 = twice as fast, ``inf`` or 0 = as fast as possible); ``mbps`` caps the data
rate. :class:`Impairments` drops (at random or by sequence number), reorders, duplicates
packets and injects garbage datagrams, reproducibly from a seed.

:class:`DCA1000Emulator` adds the configuration protocol (FORMATS.md section 4) on a UDP
port: it answers SYSTEM_CONNECT, READ_FPGA_VERSION, CONFIG_FPGA_GEN, CONFIG_PACKET_DATA,
the resets, starts sending on RECORD_START and stops on RECORD_STOP, and refuses
CONFIG_EEPROM. With ``answer=False`` it plays a board that never answers.
"""

from __future__ import annotations

import contextlib
import ipaddress
import math
import random
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

from mmphase.errors import StreamError
from mmphase.live.control import (
    Command,
    FpgaConfig,
    FpgaVersion,
    PacketConfig,
    Status,
    decode_request,
    encode_response,
)
from mmphase.radar.packets import HEADER_BYTES, PAYLOAD_BYTES, pack_header

FrameSource = Callable[[int], "bytes | bytearray | memoryview | np.ndarray"]
"""``frame(i)`` -> the raw bytes of frame i (``frame_bytes`` long; an int16 array works)."""


@dataclass(frozen=True)
class Impairments:
    """What the emulated link does to the packets.

    Parameters
    ----------
    loss : float
        Probability that a data packet is not sent.
    reorder : float
        Probability that a packet is held back and sent after 1..``reorder_depth`` later ones.
    duplicate : float
        Probability that a packet is sent a second time (after the next one).
    garbage : float
        Probability, after each data packet, of a garbage datagram (too short, too long,
        odd length, or an absurd byte count).
    drop : frozenset of int
        Sequence numbers never sent (on top of ``loss``).
    seed : int
        Seed of the random choices (same seed, same impairments).
    reorder_depth : int
        Largest delay of a reordered packet, in packets.
    """

    loss: float = 0.0
    reorder: float = 0.0
    duplicate: float = 0.0
    garbage: float = 0.0
    drop: frozenset[int] = frozenset()
    seed: int = 0
    reorder_depth: int = 3

    @property
    def any_random(self) -> bool:
        return bool(self.loss or self.reorder or self.duplicate or self.garbage)


@dataclass
class SendStats:
    """What a :class:`StreamSender` did."""

    packets: int = 0
    """Data packets cut from the recording (sent or not)."""
    datagrams: int = 0
    """Datagrams sent: data, duplicates and garbage."""
    bytes: int = 0
    """ADC bytes in the data packets cut."""
    dropped: list[tuple[int, int, int]] = field(default_factory=list)
    """``(seq, byte_count, payload_bytes)`` of each data packet not sent."""
    reordered: int = 0
    duplicated: int = 0
    garbage: int = 0
    frames: int = 0
    elapsed_s: float = 0.0

    def dropped_frames(self, frame_bytes: int) -> set[int]:
        """Frames that miss bytes because of the dropped packets."""
        frames: set[int] = set()
        for _, offset, length in self.dropped:
            frames.update(range(offset // frame_bytes, (offset + length - 1) // frame_bytes + 1))
        return frames

    @property
    def mbps(self) -> float:
        """Average ADC data rate sent, Mb/s."""
        return self.bytes * 8 / self.elapsed_s / 1e6 if self.elapsed_s > 0 else math.inf

    def as_dict(self) -> dict:
        return {
            "packets": self.packets,
            "datagrams": self.datagrams,
            "bytes": self.bytes,
            "dropped": len(self.dropped),
            "reordered": self.reordered,
            "duplicated": self.duplicated,
            "garbage": self.garbage,
            "frames": self.frames,
            "elapsed_s": self.elapsed_s,
            "mbps": self.mbps,
        }


@dataclass(frozen=True)
class SendOptions:
    """How a :class:`StreamSender` paces and sends.

    Parameters
    ----------
    frame_period_s : float
        Frame period of the radar, s.
    active_time_s : float, optional
        Active chirp time of a frame, s (default: the whole period).
    rate : float
        Speed factor of the pacing; ``inf`` or 0 = as fast as possible.
    mbps : float, optional
        Cap of the ADC data rate, Mb/s (10^6 bit/s).
    impairments : Impairments
        Loss, reordering, duplicates, garbage.
    payload_bytes : int
        Payload of a full packet (1456).
    sndbuf_bytes : int
        Socket send buffer to ask for.
    """

    frame_period_s: float = 0.1
    active_time_s: float | None = None
    rate: float = 1.0
    mbps: float | None = None
    impairments: Impairments | None = None
    payload_bytes: int = PAYLOAD_BYTES
    sndbuf_bytes: int = 4 << 20

    def __post_init__(self) -> None:
        from mmphase.errors import ConfigError

        if not self.frame_period_s > 0:
            raise ConfigError(f"frame_period_s must be > 0, got {self.frame_period_s}")
        if self.mbps is not None and not self.mbps > 0:
            raise ConfigError(f"mbps must be > 0, got {self.mbps}")
        if self.payload_bytes < 1:
            raise ConfigError(f"payload_bytes must be >= 1, got {self.payload_bytes}")


_BROADCASTS = frozenset(ipaddress.IPv4Address(a) for a in ("255.255.255.255", "192.168.33.255"))
"""The limited broadcast, and the broadcast of the DCA1000's subnet 192.168.33.0/24
(refused even on a host without that subnet, where the kernel would route it)."""


def check_destination(dest: tuple[str, int]) -> None:
    """Refuse a destination no DCA1000 sends to: multicast, broadcast, unspecified.

    The board sends to one host (192.168.33.30); a datagram to 255.255.255.255, to a
    multicast group or to 0.0.0.0 would reach every host or none.

    Raises
    ------
    StreamError
        ``dest`` does not resolve, is a multicast, broadcast, unspecified or reserved
        address, or the kernel refuses to send there (a local subnet's broadcast).
    """
    host, port = dest
    try:
        infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    except (OSError, UnicodeError):
        raise StreamError(f"dest {host}:{port}: cannot resolve {host!r} (IPv4)") from None
    for info in infos:
        address = ipaddress.IPv4Address(info[4][0])
        kind = (
            "a multicast"
            if address.is_multicast
            else "the broadcast"
            if address in _BROADCASTS
            else "the unspecified"
            if address.is_unspecified
            else "a reserved"
            if address.is_reserved
            else None
        )
        if kind is not None:
            raise StreamError(
                f"dest {host}:{port}: {address} is {kind} address; send to one host "
                "(127.0.0.1 here, the receiving PC's address otherwise)"
            )
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:  # a UDP connect sends nothing; the kernel refuses a broadcast address here
            probe.connect((host, port))
        except OSError as exc:
            raise StreamError(
                f"dest {host}:{port}: cannot send there: {exc.strerror or exc} "
                "(a broadcast address of this host's network?)"
            ) from None


def _sender(send: Callable[[Any], Any], dest: tuple[str, int]) -> Callable[[Any], None]:
    """``send`` of a connected socket that waits while the buffer is full and ignores a
    refusal (nobody listening yet: the board does not care either)."""

    def _send(data) -> None:
        while True:
            try:
                send(data)
                return
            except ConnectionRefusedError:
                return
            except BlockingIOError:
                time.sleep(0.0001)
            except OSError as exc:  # no route, a broadcast address: nothing arrives
                raise StreamError(
                    f"dest {dest[0]}:{dest[1]}: cannot send there: {exc.strerror or exc}"
                ) from None

    return _send


class StreamSender:
    """Send frames as DCA1000 raw-data datagrams.

    Parameters
    ----------
    frame : callable
        ``frame(i)`` -> bytes of frame ``i`` (``frame_bytes`` long).
    n_frames : int
        Frames to send.
    frame_bytes : int
        Bytes per frame.
    dest : (str, int)
        Where to send (the host's data port).
    options : SendOptions
        Pacing, rate cap, impairments, packet size, socket buffer.
    """

    def __init__(
        self,
        frame: FrameSource,
        n_frames: int,
        frame_bytes: int,
        dest: tuple[str, int],
        options: SendOptions | None = None,
    ) -> None:
        o = options or SendOptions()
        self.frame = frame
        self.n_frames = int(n_frames)
        self.frame_bytes = int(frame_bytes)
        self.dest = (str(dest[0]), int(dest[1]))
        self.frame_period_s = float(o.frame_period_s)
        active = self.frame_period_s if o.active_time_s is None else float(o.active_time_s)
        self.active_time_s = min(max(active, 0.0), self.frame_period_s)
        self.rate = math.inf if not o.rate or o.rate <= 0 else float(o.rate)
        self.mbps = o.mbps
        self.impairments = o.impairments or Impairments()
        self.payload_bytes = int(o.payload_bytes)
        self.sndbuf_bytes = o.sndbuf_bytes
        self.stats = SendStats()

    @classmethod
    def for_config(cls, frame: FrameSource, n_frames: int, config, dest, **options) -> StreamSender:
        """A sender paced by a :class:`~mmphase.radar.config.RadarConfig`; ``options`` are
        the other fields of :class:`SendOptions`."""
        send = SendOptions(
            frame_period_s=config.frame_period_s,
            active_time_s=config.active_frame_time_s,
            **options,
        )
        return cls(frame, n_frames, config.frame_bytes, dest, send)

    # ------------------------------------------------------------------ pacing
    def _byte_time(self, byte: int) -> float:
        """Stream time (s from the first frame's start) at which ``byte`` is produced."""
        f, pos = divmod(byte, self.frame_bytes)
        return f * self.frame_period_s + (pos + 1) / self.frame_bytes * self.active_time_s

    def run(self, stop: threading.Event | None = None) -> SendStats:
        """Send every frame (or until ``stop`` is set); returns :attr:`stats`."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.sndbuf_bytes)
        try:
            sock.connect(self.dest)
        except OSError as exc:
            sock.close()
            raise StreamError(
                f"dest {self.dest[0]}:{self.dest[1]}: cannot send there: {exc.strerror or exc} "
                "(a broadcast address of this host's network?)"
            ) from None
        try:
            self._run(sock, stop)
        finally:
            sock.close()
        return self.stats

    def _run(self, sock: socket.socket, stop: threading.Event | None) -> None:
        stats = self.stats
        imp = self.impairments
        rng = random.Random(imp.seed)
        fancy = imp.any_random or bool(imp.drop)
        size = self.payload_bytes
        buf = bytearray(HEADER_BYTES + size)
        view = memoryview(buf)
        send = sock.send
        clock = time.perf_counter
        paced = math.isfinite(self.rate)
        bits_per_s = self.mbps * 1e6 if self.mbps else None
        held: list[tuple[int, bytes]] = []  # (release after packet k, datagram)
        state = {"k": 0, "sent_any": False}
        t0 = clock()

        def emit(seq: int, offset: int, length: int) -> None:
            stats.packets += 1
            stats.bytes += length
            pack_header(view, seq, offset)
            end = offset + length
            target = 0.0
            if paced:
                target = self._byte_time(end - 1) / self.rate
            if bits_per_s is not None:
                target = max(target, end * 8 / bits_per_s)
            if target:
                ahead = t0 + target - clock()
                if ahead > 0.0005:
                    time.sleep(ahead)
            datagram = view[: HEADER_BYTES + length]
            if not fancy:
                _send(datagram)
                stats.datagrams += 1
                return
            k = state["k"] = state["k"] + 1
            if seq in imp.drop or (imp.loss and rng.random() < imp.loss):
                stats.dropped.append((seq, offset, length))
            elif imp.reorder and rng.random() < imp.reorder:
                held.append((k + rng.randint(1, imp.reorder_depth), bytes(datagram)))
                stats.reordered += 1
            else:
                _send(datagram)
                stats.datagrams += 1
                state["sent_any"] = True
                if imp.duplicate and rng.random() < imp.duplicate:
                    held.append((k + 1, bytes(datagram)))
                    stats.duplicated += 1
            if held:
                for item in [h for h in held if h[0] <= k]:
                    held.remove(item)
                    _send(item[1])
                    stats.datagrams += 1
            if imp.garbage and state["sent_any"] and rng.random() < imp.garbage:
                _send(_garbage(rng, size))
                stats.garbage += 1
                stats.datagrams += 1

        _send = _sender(send, self.dest)

        seq = 1
        offset = 0
        fill = 0  # payload bytes already in buf
        for index in range(self.n_frames):
            if stop is not None and stop.is_set():
                break
            # an ndarray is a buffer (numpy's stubs do not say so before Python 3.12)
            data = memoryview(self.frame(index)).cast("B")  # type: ignore[arg-type]
            if len(data) != self.frame_bytes:
                raise ValueError(
                    f"frame {index} has {len(data)} bytes, the config says {self.frame_bytes}"
                )
            pos = 0
            n = len(data)
            while pos < n:
                take = min(size - fill, n - pos)
                start = HEADER_BYTES + fill
                view[start : start + take] = data[pos : pos + take]
                fill += take
                pos += take
                if fill == size:
                    emit(seq, offset, size)
                    seq += 1
                    offset += size
                    fill = 0
            stats.frames += 1
        if fill and not (stop is not None and stop.is_set()):
            emit(seq, offset, fill)
        for _, datagram in held:
            _send(datagram)
            stats.datagrams += 1
        stats.elapsed_s = clock() - t0


def _garbage(rng: random.Random, payload_bytes: int) -> bytes:
    """A datagram a receiver must reject: too short, too long, odd, or an absurd byte count."""
    kind = rng.randrange(4)
    if kind == 0:
        return rng.randbytes(rng.randint(1, HEADER_BYTES + 1))
    if kind == 1:
        return rng.randbytes(HEADER_BYTES + payload_bytes + rng.randint(2, 500))
    if kind == 2:
        return rng.randbytes(HEADER_BYTES + 2 * rng.randint(1, payload_bytes // 2 - 1) + 1)
    head = bytearray(HEADER_BYTES)
    pack_header(head, rng.getrandbits(32), (rng.getrandbits(46) | 1 << 46) & ~1)
    return bytes(head) + rng.randbytes(payload_bytes)


WIRE_TIME_S = 12.3e-6
"""Time a full 1466-byte data datagram takes on the DCA1000's gigabit link, s."""


def link_mbps(packet: PacketConfig, payload_bytes: int = PAYLOAD_BYTES) -> float:
    """ADC data rate the DCA1000 sustains with a packet delay, Mb/s (FORMATS.md section 3).

    ``payload x 8 / (12.3 us + delay)``: about 673 Mb/s at 5 us, 312 Mb/s at 25 us.
    """
    return payload_bytes * 8 / (WIRE_TIME_S + packet.delay_us * 1e-6) / 1e6


class DCA1000Emulator:
    """Answer the DCA1000 configuration protocol; stream on RECORD_START.

    Parameters
    ----------
    make_sender : callable, optional
        Called on each RECORD_START to build the :class:`StreamSender` to run (a new
        recording from sequence number 1). None: the emulator only answers.
    control : (str, int)
        Address to listen on for commands (port 0 = ephemeral; see :attr:`address`).
    answer : bool
        False plays a board that receives but never answers.
    version : FpgaVersion
        What READ_FPGA_VERSION reports.
    honor_packet_delay : bool
        Cap the data rate at :func:`link_mbps` of the CONFIG_PACKET_DATA delay received
        (like the board's link); False sends as the sender is set up.
    """

    def __init__(
        self,
        make_sender: Callable[[], StreamSender] | None = None,
        *,
        control: tuple[str, int] = ("127.0.0.1", 4096),
        answer: bool = True,
        version: FpgaVersion = FpgaVersion(2, 8),  # noqa: B008 - frozen dataclass
        honor_packet_delay: bool = True,
    ) -> None:
        self.honor_packet_delay = honor_packet_delay
        self.make_sender = make_sender
        self.answer = answer
        self.version = version
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(control)
        self.sock.settimeout(0.05)
        self.commands: list[int] = []
        """Codes of the requests received, in order."""
        self.fpga_config: FpgaConfig | None = None
        self.packet_config: PacketConfig | None = None
        self.recordings: list[SendStats] = []
        self.stopped = threading.Event()
        """Set after a RECORD_STOP (or when closed, or when sending failed)."""
        self.error: StreamError | None = None
        """Why sending failed (the destination refused), if it did."""
        self.finished = threading.Event()
        """Set when a recording has been sent entirely."""
        self._sender: StreamSender | None = None
        self._sender_thread: threading.Thread | None = None
        self._sender_stop = threading.Event()
        self._closing = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def address(self) -> tuple[str, int]:
        """The (host, port) the emulator listens on for commands."""
        host, port = self.sock.getsockname()[:2]
        return host, port

    def start(self) -> DCA1000Emulator:
        """Serve in a background thread."""
        self._thread = threading.Thread(target=self.serve, name="dca1000-emulator", daemon=True)
        self._thread.start()
        return self

    def serve(self) -> None:
        """Answer requests until :meth:`close`."""
        while not self._closing.is_set():
            try:
                data, peer = self.sock.recvfrom(2048)
            except (TimeoutError, BlockingIOError):
                continue
            except OSError:
                break
            reply = self.handle(data)
            if reply is not None and self.answer:
                with contextlib.suppress(OSError):
                    self.sock.sendto(reply, peer)

    def handle(self, data: bytes) -> bytes | None:
        """The response to one request datagram (None for a malformed one)."""
        try:
            code, payload = decode_request(data)
        except ValueError:
            return None
        self.commands.append(code)
        status = Status.SUCCESS
        try:
            command = Command(code)
        except ValueError:  # CONFIG_EEPROM (0x04) and unknown codes are refused
            return encode_response(code, Status.FAILURE)
        try:
            if command is Command.READ_FPGA_VERSION:
                return encode_response(code, self.version.to_status())
            if command is Command.CONFIG_FPGA_GEN:
                self.fpga_config = FpgaConfig.from_payload(payload)
            elif command is Command.CONFIG_PACKET_DATA:
                self.packet_config = PacketConfig.from_payload(payload)
            elif command is Command.RECORD_START:
                self._start_recording()
            elif command is Command.RECORD_STOP:
                self._stop_recording()
                self.stopped.set()
            elif command is Command.SYSTEM_ERROR:
                status = Status.FAILURE
        except ValueError:
            status = Status.FAILURE
        return encode_response(code, status)

    def _start_recording(self) -> None:
        if self.make_sender is None:
            return
        if self._sender_thread is not None and self._sender_thread.is_alive():
            return
        self._sender_stop = threading.Event()
        self._sender = self.make_sender()
        if self.honor_packet_delay and self.packet_config is not None:
            cap = link_mbps(self.packet_config, self._sender.payload_bytes)
            self._sender.mbps = min(self._sender.mbps or cap, cap)
        self.finished.clear()

        def run(sender: StreamSender = self._sender, stop: threading.Event = self._sender_stop):
            try:
                self.recordings.append(sender.run(stop))
            except StreamError as exc:  # reported by the owner (``error``)
                self.error = exc
                self.stopped.set()
            self.finished.set()

        self._sender_thread = threading.Thread(target=run, name="dca1000-data", daemon=True)
        self._sender_thread.start()

    def _stop_recording(self) -> None:
        self._sender_stop.set()
        if self._sender_thread is not None:
            self._sender_thread.join(timeout=5)

    @property
    def sender(self) -> StreamSender | None:
        """The sender of the current (or last) recording."""
        return self._sender

    def close(self) -> None:
        """Stop sending and serving; close the port."""
        self._closing.set()
        self._stop_recording()
        self.stopped.set()
        if self._thread is not None:
            self._thread.join(timeout=2)
        self.sock.close()

    def __enter__(self) -> DCA1000Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["DCA1000Emulator", "Impairments", "SendOptions", "SendStats", "StreamSender"]
