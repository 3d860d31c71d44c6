"""docs/troubleshooting.md lists real messages: the literal parts of each listed message
are in the source (placeholders ``<...>`` and ``...`` stand for the variable parts).

A message is cut at placeholders, quotes, brackets and numbers (computed parts, ``!r``
quoting); each piece must be covered by at most three consecutive runs of source text
(a message is built from f-string pieces and names held in tables), so an invented or
outdated message fails."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "troubleshooting.md"
ARGPARSE = ("invalid choice", "choose from")  # argparse's own words


def _corpus() -> str:
    text = "\n".join(p.read_text() for p in sorted((ROOT / "src" / "mmphase").rglob("*.py")))
    # join implicitly concatenated string literals: "abc "\n    f"def" -> "abc def"
    text = re.sub(r"\"\s*\n\s*(?:rf|fr|f|r)?\"", "", text)
    return " ".join(text.split())


def _listed_messages() -> list[str]:
    out = []
    for line in DOC.read_text().splitlines():
        if not line.startswith("| `"):
            continue
        first = line.split(" | ")[0]
        out += re.findall(r"`([^`]+)`", first)
    return out


def _fragments(message: str) -> list[str]:
    parts = re.split(r"<[^>]*>|\.\.\.|['\[\]]|(?<![\w.])[-+]?\d[\d.e+]*(?!\w)", message)
    parts = [" ".join(p.split()).strip(" ,;:()") for p in parts]
    return [p for p in parts if len(p) >= 3]


def _covered(piece: str, corpus: str, max_runs: int = 3) -> bool:
    """``piece`` is at most ``max_runs`` consecutive substrings of ``corpus``."""
    runs, start = 0, 0
    while start < len(piece):
        end = start + 1
        while end <= len(piece) and piece[start:end] in corpus:
            end += 1
        if end == start + 1:
            return False
        start, runs = end - 1, runs + 1
        while start < len(piece) and piece[start] == " ":
            start += 1
    return runs <= max_runs


def test_the_page_lists_many_messages():
    assert len(_listed_messages()) > 150


def test_every_listed_message_is_in_the_source():
    corpus = _corpus()
    missing = []
    for message in _listed_messages():
        if any(a in message for a in ARGPARSE):
            continue
        for frag in _fragments(message):
            if not _covered(frag, corpus):
                missing.append((message, frag))
    assert not missing, "\n".join(f"{m!r}: {f!r}" for m, f in missing)
