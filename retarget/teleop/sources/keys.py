"""Key streams for the keyboard source: what was typed since the last read, never blocking.

* :class:`KeyInput`: the interface (``read() -> str``);
* :class:`ScriptedKeys`: scripted chunks, for tests and demos;
* :class:`TerminalKeys`: the terminal's stdin in cbreak mode (Unix), restored on close.
"""

from __future__ import annotations

import os
import select
import sys
from collections.abc import Iterable
from typing import Any, Protocol

#: the most bytes one read of the terminal takes
MAX_KEY_BYTES = 1024


class KeyInput(Protocol):
    """Characters typed since the last call (never blocks)."""

    def read(self) -> str: ...


class ScriptedKeys:
    """A key stream for tests and demos: each :meth:`read` returns the next chunk, then ""."""

    def __init__(self, chunks: Iterable[str]) -> None:
        self._chunks = list(chunks)
        self._next = 0

    def read(self) -> str:
        if self._next >= len(self._chunks):
            return ""
        self._next += 1
        return self._chunks[self._next - 1]


class TerminalKeys:
    """Keys from the terminal (stdin in cbreak mode, restored on :meth:`close`)."""

    def __init__(self, fd: int | None = None) -> None:
        self.fd = sys.stdin.fileno() if fd is None else fd
        self._saved: Any = None
        if os.isatty(self.fd):
            # deferred: termios and tty exist only on Unix; importing the sources must work
            # everywhere (only the terminal keyboard needs them)
            import termios
            import tty

            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)

    def read(self) -> str:
        """What was typed since the last read, at most :data:`MAX_KEY_BYTES` (an endless
        stdin, ``yes | retarget teleop --source keyboard``, cannot hold a poll)."""
        out = []
        taken = 0
        while taken < MAX_KEY_BYTES and select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, min(64, MAX_KEY_BYTES - taken))
            if not chunk:
                break
            taken += len(chunk)
            out.append(chunk.decode("utf-8", errors="ignore"))
        return "".join(out)

    def close(self) -> None:
        if self._saved is not None:
            import termios  # deferred: Unix only (see __init__)

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None
