"""The single error every map and scenario loader raises for malformed input."""

from __future__ import annotations

import os


class MapFormatError(ValueError):
    """A map or scenario file is malformed or unreadable.

    ``str()`` is one line, ``path:line: message`` (or ``path: message`` when no line applies),
    so a user can jump straight to the fault.
    """

    def __init__(self, path: str | os.PathLike[str], message: str, line: int | None = None) -> None:
        self.path = os.fspath(path)
        self.line = line  # 1-based, None when the fault is not on one line (e.g. a missing key)
        self.message = message
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {message}")

    def __reduce__(self) -> tuple[type[MapFormatError], tuple[str, str, int | None]]:
        # The default pickling would pass the formatted text as ``path``.
        return (type(self), (self.path, self.message, self.line))


def show(text: str, limit: int = 60) -> str:
    """``repr`` of offending input, cut short so a 512-cell row keeps the message readable."""
    if len(text) > limit:
        return repr(text[:limit]) + "..."
    return repr(text)
