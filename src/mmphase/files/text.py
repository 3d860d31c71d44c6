"""Text from data files and devices made safe to show: in a terminal and in Markdown.

Names and messages that come from a user's files (run names, scenario descriptions,
estimate names) or from a device (bytes read from a serial port) may hold control
characters or markup. :func:`printable` escapes control characters so that one line stays
one line and the terminal obeys no escape sequence; :func:`markdown_text` escapes the
characters that Markdown or HTML would read as markup, a table's ``|`` included.

Examples
--------
>>> printable("ok\\x1b[2Jbell\\x07\\nnext")
'ok\\\\x1b[2Jbell\\\\x07\\\\nnext'
>>> markdown_text("<img src=x> | a_b")
'&lt;img src=x&gt; \\\\| a\\\\_b'
>>> code_span("a`b")
'``a`b``'
"""

from __future__ import annotations

import re

__all__ = ["code_span", "markdown_text", "printable"]

# C0 and C1 controls, DEL, and the Unicode line and paragraph separators
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")
_MARKDOWN = re.compile(r"([\\`*_\[\]|~])")  # inline markup, links, table cells
_LEADING = re.compile(r"^([#+-])")  # a heading or a list item when a line starts with it


def _escaped(match: re.Match[str]) -> str:
    code = ord(match.group())
    named = {0x09: "\\t", 0x0A: "\\n", 0x0D: "\\r"}
    if code in named:
        return named[code]
    return f"\\x{code:02x}" if code <= 0xFF else f"\\u{code:04x}"


def printable(text: str) -> str:
    """``text`` with every control character shown as an escape (``\\x1b``, ``\\n``)."""
    return _CONTROL.sub(_escaped, text)


def markdown_text(text: object) -> str:
    """``text`` safe in Markdown prose and table cells: control characters escaped, HTML's
    ``& < >`` as entities, Markdown's inline punctuation (``| [ ] ` * _ ~ \\``) and a
    leading ``# + -`` backslashed."""
    shown = printable(str(text))
    shown = shown.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
    return _LEADING.sub(r"\\\1", _MARKDOWN.sub(r"\\\1", shown))


def code_span(text: object) -> str:
    """``text`` as a Markdown code span (shown verbatim, no HTML read): control characters
    escaped, fenced by more backticks than any run inside; a ``|`` (which would end a
    table cell even there) escaped."""
    shown = printable(str(text)).replace("|", "\\|")
    longest = max((len(r) for r in re.findall("`+", shown)), default=0)
    fence = "`" * (longest + 1)
    pad = " " if shown.startswith("`") or shown.endswith("`") else ""
    return f"{fence}{pad}{shown}{pad}{fence}"
