"""Output files that never destroy data: checks before any work, atomic writes, clean-up.

:mod:`mmphase.files.checks` refuses outputs that would fail or overwrite an input before a
command does any work; :mod:`mmphase.files.atomic` writes every file of record atomically
and cleans up after itself. Every writer of the project uses them.
"""

from mmphase.files.atomic import (
    STDOUT,
    PendingFile,
    atomic_path,
    cleanup_temp_files,
    is_stdout,
    temp_path,
)
from mmphase.files.checks import check_outputs

__all__ = [
    "STDOUT",
    "PendingFile",
    "atomic_path",
    "check_outputs",
    "cleanup_temp_files",
    "is_stdout",
    "temp_path",
]
