"""Errors letvic raises for bad user input; the CLI prints them without a traceback."""

from __future__ import annotations

from pathlib import Path


def one_line(text: str) -> str:
    """``text`` with line breaks shown as ``\\n`` / ``\\r`` (a file name or id read from a file may hold them):
    an error message stays one line."""
    return text.replace("\r", "\\r").replace("\n", "\\n")


class LetvicError(Exception):
    """Base class of user-facing errors (bad input, missing files, misconfiguration)."""


class DataFormatError(LetvicError, ValueError):
    """A dataset file is missing, unreadable or malformed.

    The message always names the file, the field (when one is at fault) and what was expected.
    """

    def __init__(self, path: str | Path, message: str, field: str | None = None) -> None:
        self.path = str(path)
        self.field = field
        self.message = message
        where = f"{self.path}" + (f", field {field!r}" if field else "")
        super().__init__(one_line(f"{where}: {message}"))

    def __reduce__(self):
        # picklable (a DataLoader worker sends it to the main process): rebuilt from its three parts
        return (type(self), (self.path, self.message, self.field))


class ConfigError(LetvicError, ValueError):
    """An invalid configuration value (the message names the key and the valid choices)."""
