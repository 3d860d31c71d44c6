"""Host wall-clock time for stream events (UTC), next to the radar's own time.

The receiver stamps packets with ``time.perf_counter()`` (monotonic, precise); these
helpers turn such a stamp into Unix time (s since 1970-01-01 UTC, from the host clock)
and into ISO 8601 text. The offset between the two clocks is read once per
:class:`WallClock`, so a stream's wall-clock times do not jump if NTP steps the clock
during it.

Examples
--------
>>> utc_iso(0.0)
'1970-01-01T00:00:00.000000Z'
>>> utc_iso(float("nan"))
''
"""

from __future__ import annotations

import math
import time
from datetime import UTC, datetime

ARRIVAL_COLUMNS = ("arrival_utc", "arrival_unix_s")
"""Columns that carry a frame's arrival at the host: ISO 8601 UTC text and Unix seconds."""


class WallClock:
    """``perf_counter`` stamps -> Unix time, with the offset read at construction."""

    def __init__(self) -> None:
        self.offset_s = time.time() - time.perf_counter()

    def unix(self, perf_s: float) -> float:
        """Unix time, s, of a ``perf_counter()`` stamp (NaN stays NaN)."""
        return perf_s + self.offset_s


def utc_iso(unix_s: float) -> str:
    """ISO 8601 UTC with microseconds and a ``Z`` (empty for NaN)."""
    if unix_s is None or not math.isfinite(unix_s):
        return ""
    text = datetime.fromtimestamp(unix_s, UTC).isoformat(timespec="microseconds")
    return text.replace("+00:00", "Z")
