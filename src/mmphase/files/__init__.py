"""Output files that never destroy data: checks before any work, atomic writes, clean-up.

:mod:`mmphase.files.checks` refuses outputs that would fail or overwrite an input before a
command does any work; :mod:`mmphase.files.atomic` writes every file of record atomically
and cleans up after itself; :mod:`mmphase.files.text` makes text from data safe to show in a
terminal or in Markdown. Every writer of the project uses them.
"""

from mmphase.files.atomic import (
    STDOUT,
    PendingFile,
    atomic_path,
    cleanup_temp_files,
    is_stdout,
    temp_path,
)
from mmphase.files.checks import RECORDING_NAMES, check_outputs, is_recording_file
from mmphase.files.dirs import PendingDir, atomic_dir
from mmphase.files.reading import read_bounded_bytes, read_bounded_text
from mmphase.files.text import markdown_text, printable

__all__ = [
    "RECORDING_NAMES",
    "STDOUT",
    "PendingDir",
    "PendingFile",
    "atomic_dir",
    "atomic_path",
    "check_outputs",
    "cleanup_temp_files",
    "is_recording_file",
    "is_stdout",
    "markdown_text",
    "printable",
    "read_bounded_bytes",
    "read_bounded_text",
    "temp_path",
]
