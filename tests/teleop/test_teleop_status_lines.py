"""The status line: rewritten in place on a terminal, plain lines in a log or a pipe."""

from __future__ import annotations

import io

from retarget.teleop.session import SessionOptions, build_session


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _run(stream: io.StringIO) -> str:
    session = build_session(
        SessionOptions(slave="sdh8", source="synthetic", rate=100, duration=0.6), status=stream
    )
    session.run(handle_signals=False)
    return stream.getvalue()


def test_a_log_gets_plain_lines() -> None:
    text = _run(io.StringIO())
    assert "\r" not in text
    lines = [line for line in text.splitlines() if line.startswith("t ")]
    assert len(lines) >= 2 and all("Hz" in line for line in lines)


def test_a_terminal_gets_one_line_rewritten() -> None:
    assert "\r" in _run(_Terminal())
