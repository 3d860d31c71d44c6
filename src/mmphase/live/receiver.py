"""The UDP receive loop of the DCA1000 data port, and a bounded frame queue.

:class:`UdpReceiver` binds the data port (4098 by default), asks the kernel for a large
receive buffer (warning when it grants less, see ``net.core.rmem_max``) and runs a tight
loop: ``recv_into`` a preallocated buffer of a non-blocking socket until it is empty, then
``select`` with a short timeout (to notice a stop request and to time out open frames).
Every datagram goes straight into a :class:`~mmphase.live.assembler.FrameAssembler`.

:class:`FrameQueue` hands finished frames from the receiver thread to the estimator
thread. It is bounded: when the consumer is too slow, the *oldest* waiting frame is
dropped (counted in :attr:`FrameQueue.dropped`), so memory stays bounded and the live
output stays current.
"""

from __future__ import annotations

import collections
import contextlib
import select
import socket
import sys
import threading
import time
from collections.abc import Callable

from mmphase.errors import StreamError
from mmphase.live.assembler import AssembledFrame, FrameAssembler

DEFAULT_DATA_PORT = 4098
"""UDP port the DCA1000 sends raw ADC data to."""

DEFAULT_HOST = "127.0.0.1"
"""Local address listened on when nothing else is said: loopback only. A real DCA1000
sends to 192.168.33.30 (the host's address on the board's subnet): pass that, or
"0.0.0.0" for every interface."""

DEFAULT_RCVBUF_BYTES = 8 << 20
"""Receive buffer asked for when nothing else is said (8 MiB)."""


def _warn(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr)


class UdpReceiver:
    """A bound UDP socket on the data port and its receive loop.

    Parameters
    ----------
    host : str
        Local address to bind (default 127.0.0.1, loopback only; the DCA1000 sends to
        192.168.33.30, "0.0.0.0" = every interface).
    port : int
        Local port (4098; 0 = an ephemeral port, see :attr:`address`).
    rcvbuf_bytes : int
        Socket receive buffer to ask for, bytes (>= 2 frames is advised).
    warn : callable
        Where warnings go (default: a line on stderr). They are also kept in
        :attr:`warnings`.

    Raises
    ------
    StreamError
        When the address cannot be bound (in use, not an address of this host).
    """

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_DATA_PORT,
        *,
        rcvbuf_bytes: int = DEFAULT_RCVBUF_BYTES,
        warn: Callable[[str], None] | None = _warn,
    ) -> None:
        self.warnings: list[str] = []
        self._warn = warn
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, int(rcvbuf_bytes))
        try:
            sock.bind((host, port))
        except OSError as exc:
            sock.close()
            raise StreamError(
                f"cannot listen on UDP {host}:{port}: {exc.strerror or exc} (is another "
                "receiver running, or is the address not one of this host?)"
            ) from exc
        sock.setblocking(False)
        self.sock = sock
        self.rcvbuf_requested = int(rcvbuf_bytes)
        # Linux reports twice the value it books (the kernel's own overhead), capped at
        # 2 x net.core.rmem_max.
        granted = sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)
        self.rcvbuf_granted = granted // 2 if sys.platform.startswith("linux") else granted
        if self.rcvbuf_granted < self.rcvbuf_requested:
            self._note(
                f"the kernel granted a UDP receive buffer of {self.rcvbuf_granted / 1e6:.2f} MB, "
                f"{self.rcvbuf_requested / 1e6:.2f} MB was asked for: packets may be lost in "
                "bursts; raise the limit with `sudo sysctl -w net.core.rmem_max="
                f"{self.rcvbuf_requested}`"
            )
        self._running = False

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port)."""
        host, port = self.sock.getsockname()[:2]
        return host, port

    def _note(self, message: str) -> None:
        self.warnings.append(message)
        if self._warn is not None:
            self._warn(message)

    def run(
        self,
        assembler: FrameAssembler,
        *,
        poll_s: float = 0.005,
        stop: threading.Event | None = None,
        until: Callable[[], bool] | None = None,
    ) -> None:
        """Receive into ``assembler`` until :meth:`stop` (or ``stop`` is set, or ``until()``).

        ``until`` is checked when the socket is idle; :meth:`FrameAssembler.poll`
        is called then too, and at least every 4096 datagrams.
        """
        sock = self.sock
        buf = bytearray(65536)  # larger than any datagram: oversize ones are seen as such
        view = memoryview(buf)
        recv_into = sock.recv_into
        add = assembler.add
        clock = time.perf_counter
        wait = select.select
        self._running = True
        count = 0
        try:
            while self._running:
                try:
                    n = recv_into(buf)
                except BlockingIOError:
                    now = clock()
                    assembler.poll(now)
                    if (stop is not None and stop.is_set()) or (until is not None and until()):
                        break
                    wait((sock,), (), (), poll_s)
                    continue
                except ConnectionRefusedError:  # an ICMP error from an earlier send
                    continue
                add(view, n, clock())
                count += 1
                if not count & 4095:
                    assembler.poll(clock())
                    if stop is not None and stop.is_set():
                        break
        finally:
            self._running = False

    def stop(self) -> None:
        """Ask :meth:`run` to return (from another thread); it does within ``poll_s``."""
        self._running = False

    def close(self) -> None:
        """Close the socket."""
        self._running = False
        self.sock.close()

    def __enter__(self) -> UdpReceiver:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class FrameQueue:
    """A bounded FIFO of finished frames that drops the oldest when full.

    Parameters
    ----------
    maxsize : int
        Frames kept waiting at most (memory: ``maxsize x frame_bytes``).
    warn : callable, optional
        Called with a message the first time a frame is dropped and then every
        ``warn_every`` drops.
    """

    def __init__(
        self, maxsize: int = 4, *, warn: Callable[[str], None] | None = _warn, warn_every: int = 50
    ) -> None:
        if maxsize < 1:
            raise ValueError("maxsize must be >= 1")
        self.maxsize = maxsize
        self._items: collections.deque[AssembledFrame] = collections.deque()
        self._cond = threading.Condition()
        self._closed = False
        self.dropped = 0
        """Frames dropped because the consumer was too slow."""
        self.dropped_indices: collections.deque[int] = collections.deque(maxlen=1000)
        """Indices of the last (up to 1000) dropped frames."""
        self.warnings: list[str] = []
        self._warn = warn
        self._warn_every = warn_every

    def put(self, frame: AssembledFrame) -> None:
        """Add a frame; drop the oldest waiting one if the queue is full."""
        with self._cond:
            if len(self._items) >= self.maxsize:
                old = self._items.popleft()
                self.dropped += 1
                self.dropped_indices.append(old.index)
                if self.dropped == 1 or self.dropped % self._warn_every == 0:
                    message = (
                        f"the estimator is slower than the stream: dropped frame {old.index} "
                        f"({self.dropped} dropped so far)"
                    )
                    self.warnings.append(message)
                    if self._warn is not None:
                        self._warn(message)
            self._items.append(frame)
            self._cond.notify()

    def get(self, timeout: float | None = None) -> AssembledFrame | None:
        """The oldest frame; None on timeout or when closed and empty."""
        with self._cond:
            if not self._items and not self._closed:
                self._cond.wait(timeout)
            if self._items:
                return self._items.popleft()
            return None

    def close(self) -> None:
        """No more frames will come: wake the consumer."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    @property
    def closed(self) -> bool:
        """True once :meth:`close` was called."""
        return self._closed

    def __len__(self) -> int:
        return len(self._items)
