"""Frame assembly from DCA1000 datagrams, by byte count (FORMATS.md section 3).

:class:`FrameAssembler` places each payload at its absolute stream offset (the u48 byte
count), so frames come out right whatever their size relative to the 1456-byte payload,
in whatever order the packets arrive. It keeps a small window of open frames and
finishes a frame, in stream order, when

- all its bytes have arrived (``finished_by="complete"``);
- a later frame completes, or the stream has moved ``reorder_bytes`` past its end
  (``"passed"``): the missing bytes are lost, they stay zero;
- no packet at all arrived for ``timeout_s`` (``"timeout"``), or :meth:`flush` is called.

A frame that no packet touched at all (a burst loss) is still finished, empty, so that
every frame of the stream comes out once. Duplicates (same sequence number) are ignored;
packets for frames already finished are counted as ``late`` and dropped; datagrams of the
wrong length, with an odd or absurd byte count (more than ``max_ahead_frames`` beyond the
newest frame, or past the configured number of frames) are counted as ``garbage`` and
dropped. When ``resync_packets`` packets that agree among themselves fall outside the
window over ``confirm_s`` or more with no packet of the stream in between (the board
restarted, or the receiver lost a long stretch), the assembler finishes what it has and
starts again at the new position (``stats.resyncs``).

The stream is anchored on agreement, not on the first plausible datagram: packets are
held until ``anchor_packets`` of them agree (sequence number and byte count advancing
together, ``count_b - count_a = (seq_b - seq_a) x payload_a``); the held packets that
agree are then placed, the others counted as garbage. A stray datagram with a plausible
header before the board's first packet thus costs nothing. A stream too short to reach
the agreement (one or two packets) is anchored on its best group at the timeout or at
:meth:`flush` (a lone datagram only if it looks like the start of a recording: a small
sequence number and byte count). Sequence numbers are compared modulo 2**32 (they
wrap). Every datagram that is not placed is counted once: ``duplicates + late + garbage``
(``stats.discarded``).

The anchor is provisional until the stream shows that it keeps going: it is confirmed at
once when it starts like a recording (RECORD_START: small sequence numbers from byte
count 0), else once its packets have spanned ``confirm_s`` (a stale burst, flushed from a
buffer, arrives at once; the board's stream lasts), or when it has finished
``max_pending`` frames, or at :meth:`flush`. Until then its finished frames are held back,
not emitted. Out-of-window packets that agree among themselves are a rival stream: when
``anchor_packets`` of them agree (once the anchor is confirmed: ``resync_packets``, over
at least ``confirm_s``) and no packet of the anchored stream came in between, the rival
takes over. A provisional
stream that loses is discarded (its packets counted as garbage, none of its frames
emitted); a confirmed one is finished (``stats.resyncs``) and the rival is placed from
its first packet on, none of its packets lost.

The per-packet path does a header unpack, a few integer comparisons, one dict look-up
and one memoryview slice copy; no numpy call and no object per packet.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mmphase.radar.packets import HEADER_BYTES, PAYLOAD_BYTES

_HEADER = struct.Struct("<IIH")
_SEQ_MOD = 1 << 32  # sequence numbers are u32 and wrap


def _agree(a: list, b: list) -> bool:
    """Two held datagrams ``[bytes, seq, offset, ...]`` whose sequence numbers and byte
    counts advance together (within 64 packets, modulo 2**32 for the sequence)."""
    if a[1] == b[1]:
        return False
    ds = (b[1] - a[1]) % _SEQ_MOD
    if ds >= _SEQ_MOD // 2:
        a, b, ds = b, a, _SEQ_MOD - ds
    return ds <= 64 and b[2] - a[2] == ds * (len(a[0]) - HEADER_BYTES)


def _stream_key(seq: int, offset: int, payload: int) -> tuple[int, int]:
    """The same for the packets of one stream with ``payload``-byte payloads: byte count
    minus sequence number x payload (invariant when the sequence number wraps)."""
    return payload, (offset - seq * payload) % (_SEQ_MOD * max(payload, 1))


def _uncount(keys: dict, key) -> None:
    keys[key] -= 1
    if not keys[key]:
        del keys[key]


@dataclass
class AssembledFrame:
    """One frame of the byte stream, finished.

    Attributes
    ----------
    index : int
        Frame index in the stream: byte offset // frame_bytes (0 = first frame after
        RECORD_START).
    data : np.ndarray
        uint8, shape ``(frame_bytes,)``; bytes that never arrived are zero.
    received_bytes : int
        Bytes of this frame that arrived.
    n_packets : int
        Packets that carried bytes of this frame.
    first_packet_time, last_packet_time : float
        ``time.perf_counter()`` of the first and the last arrival of a packet of this
        frame, s (NaN when no packet arrived).
    finished_by : str
        ``"complete"``, ``"passed"``, ``"timeout"`` or ``"flush"``.
    """

    index: int
    data: np.ndarray
    received_bytes: int
    n_packets: int
    first_packet_time: float
    last_packet_time: float
    finished_by: str

    @property
    def frame_bytes(self) -> int:
        """Size of the frame, bytes."""
        return int(self.data.size)

    @property
    def missing_bytes(self) -> int:
        """Bytes that never arrived (zero-filled)."""
        return self.frame_bytes - self.received_bytes

    @property
    def complete(self) -> bool:
        """True when every byte of the frame arrived."""
        return self.received_bytes >= self.frame_bytes

    @property
    def loss_fraction(self) -> float:
        """Missing bytes / frame bytes, in [0, 1]."""
        return self.missing_bytes / self.frame_bytes

    def values(self) -> np.ndarray:
        """The frame as int16 ADC values (a view of :attr:`data`, little-endian)."""
        return self.data.view("<i2")


@dataclass
class StreamStats:
    """Counters of a stream (all since the start)."""

    datagrams: int = 0
    """Datagrams seen, garbage included."""
    packets: int = 0
    """Data packets placed (not duplicate, not late, not garbage)."""
    bytes: int = 0
    """ADC bytes placed."""
    duplicates: int = 0
    late: int = 0
    """Packets whose frame had already been finished."""
    garbage: int = 0
    """Datagrams of the wrong length or with an odd or absurd byte count."""
    resyncs: int = 0
    frames_complete: int = 0
    frames_incomplete: int = 0
    frames_empty: int = 0
    """Frames that no packet reached (counted in frames_incomplete too)."""
    skipped_frames: int = 0
    """Frames jumped over by a resync (never finished)."""
    missing_bytes: int = 0
    """Zero-filled bytes in finished frames."""
    max_seq: int = 0
    """Newest sequence number placed (modulo 2**32)."""

    @property
    def discarded(self) -> int:
        """Datagrams not placed: duplicates, late packets and garbage."""
        return self.duplicates + self.late + self.garbage

    @property
    def frames(self) -> int:
        """Frames finished."""
        return self.frames_complete + self.frames_incomplete

    def lost_packets_estimate(self, payload_bytes: int = PAYLOAD_BYTES) -> int:
        """Missing bytes in whole payloads (rounded up)."""
        return -(-self.missing_bytes // payload_bytes)

    def as_dict(self) -> dict[str, int]:
        """The counters as a JSON-ready mapping."""
        out = {k: int(v) for k, v in self.__dict__.items()}
        out["frames"] = self.frames
        out["discarded"] = self.discarded
        out["lost_packets_estimate"] = self.lost_packets_estimate()
        return out


class _Open:
    """A frame being filled (internal)."""

    __slots__ = ("array", "first", "last", "packets", "received", "view")

    def __init__(self, frame_bytes: int, now: float) -> None:
        self.array = np.zeros(frame_bytes, dtype=np.uint8)
        self.view = self.array.data
        self.received = 0
        self.packets = 0
        self.first = now
        self.last = now


@dataclass
class FrameAssembler:
    """Assemble frames from raw-data datagrams.

    Parameters
    ----------
    frame_bytes : int
        Bytes per frame (``RadarConfig.frame_bytes``).
    emit : callable, optional
        Called with each finished :class:`AssembledFrame`, in stream order. Default:
        append to :attr:`ready`.
    num_frames : int
        Frames the radar sends (0 = endless); byte counts past them are garbage.
    expected_frames : int
        Frames the stream should hold (0 = unknown): when it goes idle, the missing ones
        at its end are finished empty. Unlike ``num_frames``, later frames are accepted.
    reorder_bytes : int
        How far past a frame's end the stream must move before an incomplete frame is
        given up (default 64 payloads): the tolerance for reordered packets.
    timeout_s : float
        Finish every open frame when no packet arrived for this long, s. Keep it above
        the frame period: the tail of a frame may only come with the next frame's data.
    max_ahead_frames : int
        A byte count more than this many frames beyond the newest frame is garbage.
    payload_bytes : int
        Largest payload accepted (1456).
    resync_packets : int
        Out-of-window packets that agree among themselves, over at least ``confirm_s``
        and with no packet of the stream in between, that make the assembler restart
        there.
    dedupe_window : int
        Sequence numbers remembered for duplicate detection (a power of two).
    anchor_packets : int
        Packets that must agree (sequence and byte count advancing together) before the
        stream is anchored; at most ``hold_packets`` datagrams are held meanwhile.
    hold_packets : int
        Datagrams held before the anchor (and out-of-window datagrams kept as a rival
        stream); beyond, the oldest is dropped.
    confirm_s : float
        Time span of its packets that confirms a provisional anchor, s.
    max_pending : int
        Frames a provisional anchor may finish before it is confirmed anyway (memory).
    """

    frame_bytes: int
    emit: Callable[[AssembledFrame], None] | None = None
    num_frames: int = 0
    expected_frames: int = 0
    reorder_bytes: int = 64 * PAYLOAD_BYTES
    timeout_s: float = 0.25
    max_ahead_frames: int = 8
    payload_bytes: int = PAYLOAD_BYTES
    resync_packets: int = 64
    dedupe_window: int = 1 << 18
    anchor_packets: int = 3
    hold_packets: int = 64
    confirm_s: float = 0.02
    max_pending: int = 16
    stats: StreamStats = field(default_factory=StreamStats)
    ready: list[AssembledFrame] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.frame_bytes < 2 or self.frame_bytes % 2:
            raise ValueError(f"frame_bytes must be a positive even number, got {self.frame_bytes}")
        if self.dedupe_window & (self.dedupe_window - 1):
            raise ValueError("dedupe_window must be a power of two")
        if self.emit is None:
            self.emit = self.ready.append
        self._open: dict[int, _Open] = {}
        # duplicate detection: one byte per slot seq % window, holding a tag of the
        # sequence number's "generation" (seq // window % 255 + 1, never 0); no object
        # per packet
        self._seen = bytearray(self.dedupe_window)
        self._mask = self.dedupe_window - 1
        self._shift = self.dedupe_window.bit_length() - 1
        self._next = -1  # next frame to finish; -1 before the first packet
        self._newest = -1  # newest frame touched
        self._pass_at = 0  # stream end offset that finishes frame self._next
        self._last_time = 0.0
        self._stream_time = 0.0  # the last packet placed of a confirmed stream
        self._min_len = HEADER_BYTES + 2
        self._max_len = HEADER_BYTES + self.payload_bytes
        # before the anchor: held datagrams [bytes, seq, offset, time, agreeing count]
        self._held: list[list[Any]] = []
        self._held_keys: dict[tuple[int, int], int] = {}  # held datagrams per stream key
        self._held_ids: set[tuple[int, int]] = set()  # (seq, byte count) held
        # after it: out-of-window datagrams [bytes, seq, offset, time, stream key, counted
        # as]; per stream key (see _stream_key) how many of them
        self._rival: list[list[Any]] = []
        self._rival_keys: dict[tuple[int, int], int] = {}
        self._rival_seqs: set[int] = set()
        self._rival_since: dict[tuple[int, int], float] = {}  # first arrival per key
        self._confirmed = False
        self._pending: list[AssembledFrame] = []  # finished, held back until confirmed
        self._stream_t0 = 0.0  # arrival of the anchored stream's first packet
        self._stream_packets = self._stream_bytes = 0
        self._max_seq_before = 0

    # ------------------------------------------------------------------ per packet
    def add(self, datagram: bytes | bytearray | memoryview, n: int, now: float) -> None:
        """Take one datagram of ``n`` bytes (``datagram[:n]``) received at ``now``."""
        stats = self.stats
        stats.datagrams += 1
        if n < self._min_len or n > self._max_len or n & 1:
            stats.garbage += 1
            return
        seq, low, high = _HEADER.unpack_from(datagram, 0)
        offset = low | high << 32
        if offset & 1:
            stats.garbage += 1
            return
        if self.num_frames and offset // self.frame_bytes >= self.num_frames:
            stats.garbage += 1
            return
        if self._next < 0:
            self._hold(bytes(datagram[:n]), seq, offset, now)
            return
        self._accept(datagram, n, now, seq, offset)

    def _accept(
        self, datagram: bytes | bytearray | memoryview, n: int, now: float, seq: int, offset: int
    ) -> None:
        """Place one well-formed datagram of an anchored stream."""
        stats = self.stats
        fb = self.frame_bytes
        end = offset + n - HEADER_BYTES
        first = offset // fb
        slot = seq & self._mask
        tag = (seq >> self._shift) % 255 + 1  # 1..255: 0 is "never seen", wraps safely
        if first > self._newest + self.max_ahead_frames or (end - 1) // fb < self._next:
            if first > self._newest:
                kind = "garbage"
            elif self._seen[slot] == tag:
                kind = "duplicates"
            else:
                kind = "late"
            setattr(stats, kind, getattr(stats, kind) + 1)
            self._add_rival([bytes(datagram[:n]), seq, offset, now, 0, kind])
            return
        if self._seen[slot] == tag:
            stats.duplicates += 1
            return
        self._seen[slot] = tag
        if self._rival:  # the anchored stream goes on: the rival was not a stream
            self._clear_rival()
        self._last_time = now
        if self._confirmed:
            self._stream_time = now
        self._stream_packets += 1
        self._stream_bytes += end - offset
        if not self._confirmed and now - self._stream_t0 >= self.confirm_s:
            self._confirm()
        if 0 < (seq - stats.max_seq) % _SEQ_MOD < _SEQ_MOD // 2 or not stats.packets:
            stats.max_seq = seq
        stats.packets += 1
        stats.bytes += end - offset
        # place, frame by frame (a payload may straddle a boundary)
        pos = offset
        src = HEADER_BYTES
        completed = False
        while pos < end:
            f = pos // fb
            base = f * fb
            stop = min(end, base + fb)
            size = stop - pos
            if f >= self._next:
                frame = self._open.get(f)
                if frame is None:
                    frame = self._open[f] = _Open(fb, now)
                    if f > self._newest:
                        self._newest = f
                frame.view[pos - base : stop - base] = datagram[src : src + size]
                frame.received += size
                frame.packets += 1
                frame.last = now
                if frame.received >= fb:
                    completed = True
            pos = stop
            src += size
        if end >= self._pass_at:
            self._finish_through((end - self.reorder_bytes) // fb - 1, "passed")
        if completed:
            self._finish_completed()

    def _finish_completed(self) -> None:
        """Finish the next frames while they are complete (frames come out in order)."""
        fb = self.frame_bytes
        while True:
            frame = self._open.get(self._next)
            if frame is None or frame.received < fb:
                return
            self._finish_through(self._next, "complete")

    # ------------------------------------------------------------------ anchoring
    def _hold(self, data: bytes, seq: int, offset: int, now: float) -> None:
        """Hold a datagram before the anchor (a bounded window, O(1) per datagram);
        anchor when enough of them are of one stream."""
        ids = self._held_ids
        if (seq, offset) in ids:
            self.stats.duplicates += 1
            return
        key = _stream_key(seq, offset, len(data) - HEADER_BYTES)
        held, keys = self._held, self._held_keys
        held.append([data, seq, offset, now, key])
        ids.add((seq, offset))
        count = keys[key] = keys.get(key, 0) + 1
        if count >= self.anchor_packets:
            self._anchor(key)
        elif len(held) > self.hold_packets:
            old = held.pop(0)
            ids.discard((old[1], old[2]))
            _uncount(keys, old[4])
            self.stats.garbage += 1

    def _anchor(self, key: tuple[int, int] | None = None) -> None:
        """Start the stream at the held packets of stream ``key`` (default: the largest
        group) and place them; the rest of the held datagrams are garbage."""
        held, keys = self._held, self._held_keys
        self._held, self._held_keys, self._held_ids = [], {}, set()
        if not held:
            return
        if key is None:
            key = max(keys, key=keys.__getitem__)  # the oldest of the largest groups
            ref = next(h for h in held if h[4] == key)
            start_like = ref[1] <= self.resync_packets and (
                ref[2] // self.frame_bytes <= self.max_ahead_frames
            )
            lone = keys[key] == 1 and not any(_agree(ref, h) for h in held if h is not ref)
            if lone and not start_like:
                # one lone datagram that nothing confirms: not a stream
                self.stats.garbage += len(held)
                return
        ref = next(h for h in held if h[4] == key)
        # a stream's last, shorter payload has a key of its own: the agreement finds it
        group = [h for h in held if h[4] == key or _agree(ref, h)]
        self.stats.garbage += len(held) - len(group)
        self._place(group)

    def _place(self, group: list[list]) -> None:
        """Start the stream at the first of ``group`` (datagrams of one stream) and place
        them all."""
        first_packet = min(group, key=lambda h: h[2])
        first = first_packet[2] // self.frame_bytes
        # the first packets after RECORD_START (small sequence numbers) may come
        # reordered: start at frame 0 then; a stream joined later starts where it is
        early = first_packet[1] <= self.resync_packets and first <= self.max_ahead_frames
        self._start_at(0 if early else first)
        self._confirmed = False
        self._stream_t0 = min(h[3] for h in group)
        self._stream_packets = self._stream_bytes = 0
        self._max_seq_before = self.stats.max_seq
        for h in group:
            self._accept(h[0], len(h[0]), h[3], h[1], h[2])
        if early and not self._confirmed:
            self._confirm()  # RECORD_START: the board's own stream

    # ------------------------------------------------------------------ rival stream
    def _add_rival(self, entry: list) -> None:
        """Keep an out-of-window datagram (a bounded window, O(1) per datagram); switch
        when enough of them are of one stream: ``anchor_packets`` against a provisional
        anchor; ``resync_packets`` spanning ``confirm_s`` against a confirmed one (a stale
        burst arrives at once: it never displaces the board's stream)."""
        seq = entry[1]
        if seq in self._rival_seqs:
            return  # a duplicate within the rival: it proves nothing
        key = entry[4] = _stream_key(seq, entry[2], len(entry[0]) - HEADER_BYTES)
        rival, keys, since = self._rival, self._rival_keys, self._rival_since
        rival.append(entry)
        self._rival_seqs.add(seq)
        count = keys[key] = keys.get(key, 0) + 1
        since.setdefault(key, entry[3])
        if not self._confirmed:
            switch = count >= self.anchor_packets
        else:
            switch = count >= self.resync_packets and entry[3] - since[key] >= self.confirm_s
        if switch:
            self._switch(key)
        elif len(rival) > self.hold_packets:
            old = rival.pop(0)
            self._rival_seqs.discard(old[1])
            _uncount(keys, old[4])
            if old[4] not in keys:
                del since[old[4]]

    def _clear_rival(self) -> None:
        self._rival = []
        self._rival_keys.clear()
        self._rival_seqs.clear()
        self._rival_since.clear()

    def _switch(self, key: tuple[int, int]) -> None:
        """The rival stream of ``key`` takes over: finish (confirmed) or discard
        (provisional) the anchored stream, then anchor on the rival's packets."""
        stats = self.stats
        rival = self._rival
        self._clear_rival()
        group = [h for h in rival if h[4] == key]
        for h in group:  # counted as discarded when they came; placed now
            setattr(stats, h[5], getattr(stats, h[5]) - 1)
        if self._confirmed:
            self.flush()
            stats.resyncs += 1
            f = min(h[2] for h in group) // self.frame_bytes
            if f > self._next:
                stats.skipped_frames += f - self._next
        else:
            self._drop_provisional()
        self._open.clear()
        self._seen = bytearray(self.dedupe_window)
        self._next = self._newest = -1
        self._place(group)

    def _drop_provisional(self) -> None:
        """Discard the provisional stream: its packets become garbage, its frames go."""
        stats = self.stats
        stats.packets -= self._stream_packets
        stats.bytes -= self._stream_bytes
        stats.garbage += self._stream_packets
        stats.max_seq = self._max_seq_before
        self._stream_packets = self._stream_bytes = 0
        self._pending.clear()
        self._open.clear()
        self._next = self._newest = -1

    def _confirm(self) -> None:
        """The anchored stream is the board's: emit the frames held back."""
        self._confirmed = True
        self._stream_time = self._last_time
        pending, self._pending = self._pending, []
        for frame in pending:
            self._emit(frame)

    # ------------------------------------------------------------------ housekeeping
    def poll(self, now: float) -> None:
        """Finish every open frame when the stream has been idle for ``timeout_s``.

        With ``expected_frames``, frames up to that count that never came are finished
        too (empty): the stream has ended without them.
        """
        if self._next < 0 and self._held and now - self._held[-1][3] >= self.timeout_s:
            self._anchor()  # a short stream that never reached the agreement
        if self._next < 0 or now - self._last_time < self.timeout_s or not self._confirmed:
            return  # a provisional stream waits: for a rival, its confirmation or flush
        last = max(self._open) if self._open else -1
        if self.expected_frames:
            last = max(last, self.expected_frames - 1)
        if last >= self._next:
            self._finish_through(last, "timeout")

    def flush(self, provisional: bool = True) -> None:
        """Finish every open frame now (end of stream).

        A provisional stream (not confirmed yet, see the module) is confirmed then, or,
        with ``provisional=False``, discarded as garbage unless it starts like a
        recording: a live session that ends on one has seen no more than a burst.
        """
        if self._next < 0:
            self._anchor()
        if self._next >= 0 and not self._confirmed:
            if provisional:
                self._confirm()  # the end: nothing came to contradict it
            else:
                self._drop_provisional()
        if self._open:
            self._finish_through(max(self._open), "flush")

    @property
    def next_frame(self) -> int:
        """Index of the next frame to be finished (-1 before the first packet)."""
        return self._next

    @property
    def last_stream_time(self) -> float:
        """``perf_counter()`` of the last data packet placed in a confirmed stream (0
        before the first): what ``--idle-exit`` counts from."""
        return self._stream_time

    @property
    def last_packet_time(self) -> float:
        """``perf_counter()`` of the last data packet placed (0 before the first)."""
        return self._last_time

    @property
    def open_frames(self) -> int:
        """Frames being filled or held back (1 while datagrams are held before the
        anchor)."""
        return len(self._open) + len(self._pending) + bool(self._held)

    @property
    def confirmed(self) -> bool:
        """The anchored stream is confirmed (False before the anchor)."""
        return self._next >= 0 and self._confirmed

    def _start_at(self, frame: int) -> None:
        self._next = frame
        self._newest = frame
        self._pass_at = (frame + 1) * self.frame_bytes + self.reorder_bytes

    def _emit(self, done: AssembledFrame) -> None:
        """Count a finished frame and hand it out."""
        stats = self.stats
        if not done.received_bytes:
            stats.frames_empty += 1
        if done.complete:
            stats.frames_complete += 1
        else:
            stats.frames_incomplete += 1
            stats.missing_bytes += done.missing_bytes
        assert self.emit is not None  # set in __post_init__
        self.emit(done)

    def _finish_through(self, last: int, reason: str) -> None:
        """Finish frames ``self._next .. last`` in order."""
        fb = self.frame_bytes
        nan = float("nan")
        for f in range(self._next, last + 1):
            frame = self._open.pop(f, None)
            if frame is None:
                done = AssembledFrame(f, np.zeros(fb, dtype=np.uint8), 0, 0, nan, nan, reason)
            else:
                why = "complete" if frame.received >= fb else reason
                done = AssembledFrame(
                    f, frame.array, frame.received, frame.packets, frame.first, frame.last, why
                )
            if self._confirmed:
                self._emit(done)
            else:
                self._pending.append(done)
        if not self._confirmed and len(self._pending) > self.max_pending:
            self._confirm()  # a long stream, not a burst (and memory stays bounded)
        if last + 1 > self._next:
            self._next = last + 1
            self._pass_at = (self._next + 1) * fb + self.reorder_bytes
            if self._newest < self._next - 1:
                self._newest = self._next - 1
            if reason != "complete":
                self._finish_completed()
