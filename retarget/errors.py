"""Every error class of the project, in one hierarchy under :class:`RetargetError`.

Every message names what was wrong, where, and what would be accepted. The CLI turns any
:class:`RetargetError` into one line on stderr and exit code 2. This module imports nothing of
the project, so every layer may use it; ``retarget`` re-exports every class.

    RetargetError
    +-- DescriptorError, UnknownHandError, RegistryError, CalibrationError, XmlImportError
    +-- InputError
    |   +-- RecordingError, PoseFileError, DeviceDataError, MessageError
    +-- OutputError, MappingError, ArmError, ViewerError
    +-- TeleopError
        +-- LayoutError, SourceError, GloveCalibrationError

Messages stay short whatever the input: :func:`quote` and :func:`shorten` quote at most
:data:`QUOTE_CHARS` characters of any value from outside, and a message longer than
:data:`MAX_MESSAGE_CHARS` is cut in the middle when the error is made.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping

#: at most this many characters of any input value are quoted in a message
QUOTE_CHARS = 200
#: a longer message is cut in the middle (a safety net; messages quote inputs with :func:`quote`)
MAX_MESSAGE_CHARS = 2000


def shorten(text: object, limit: int = QUOTE_CHARS) -> str:
    """``text`` (a path, a name, a line), or its start and end around a mark saying how much was
    left out when it is longer than ``limit`` characters."""
    text = str(text)
    if len(text) <= limit:
        return text
    mark = f" ...[{len(text) - limit:,} characters]... "
    head = max(0, (limit * 2) // 3)
    tail = max(0, limit - head)
    return text[:head] + mark + text[len(text) - tail :]


def _bounded_repr(value: object, budget: int, depth: int) -> str:
    if isinstance(value, (str, bytes)):
        if len(value) <= budget:
            return repr(value)
        return repr(value[:budget]) + f"...({len(value):,} characters)"
    if value is None or isinstance(value, (bool, float)):
        return repr(value)
    if isinstance(value, int):
        if value.bit_length() <= 128:
            return repr(value)
        digits = int(value.bit_length() * math.log10(2)) + 1
        return f"<an integer of about {digits:,} digits>"
    if isinstance(value, (list, tuple, Mapping)):
        opening, closing = ("{", "}") if isinstance(value, Mapping) else "[]"
        if isinstance(value, tuple):
            opening, closing = "(", ")"
        if depth >= 3:
            return f"{opening}...{closing}"
        items = value.items() if isinstance(value, Mapping) else value
        parts: list[str] = []
        used = 2
        for count, item in enumerate(items):
            if used > budget or count >= 10:
                parts.append(f"... ({len(value):,} items)")
                break
            if isinstance(value, Mapping):
                key, val = item
                part = (
                    _bounded_repr(key, budget // 2, depth + 1)
                    + ": "
                    + _bounded_repr(val, budget // 2, depth + 1)
                )
            else:
                part = _bounded_repr(item, budget // 2, depth + 1)
            parts.append(part)
            used += len(part) + 2
        return opening + ", ".join(parts) + closing
    try:
        return shorten(repr(value), budget)
    except Exception:  # a value whose repr fails is still named
        return f"<{type(value).__name__}>"


def quote(value: object, limit: int = QUOTE_CHARS) -> str:
    """``repr(value)`` for a message, at most about ``limit`` characters whatever the value: long
    strings and containers are cut with a count, huge integers give their number of digits."""
    text = _bounded_repr(value, limit, 0)
    if len(text) > limit + 40:
        text = text[:limit] + "..."
    return text


def plain(name: str, limit: int = 60) -> str:
    """A name for a list in a message: as it is when it is printable and short, else quoted
    (a newline or a control character never reaches a message raw)."""
    if name.isprintable() and 0 < len(name) <= limit and name.strip() == name:
        return name
    return quote(name, limit)


def plain_list(names: Iterable[str], limit: int = 10) -> str:
    """``choice_list`` of :func:`plain` names: at most ``limit`` of them, then the count."""
    return choice_list([plain(n) for n in names], limit)


class RetargetError(Exception):
    """Root of every error raised on bad user input or configuration.

    A message over :data:`MAX_MESSAGE_CHARS` characters is cut in the middle, so one line on
    stderr stays one readable line.
    """

    def __init__(self, *args: object) -> None:
        if len(args) == 1 and isinstance(args[0], str) and len(args[0]) > MAX_MESSAGE_CHARS:
            args = (shorten(args[0], MAX_MESSAGE_CHARS),)
        super().__init__(*args)


class DescriptorError(RetargetError):
    """A hand descriptor (TOML) is malformed: unknown field, joint, tag, bad origin, missing file."""


class UnknownHandError(RetargetError):
    """A hand name that no registry folder holds."""


class RegistryError(RetargetError):
    """Adding to or reading from a registry folder failed (name taken, folder not writable)."""


class InputError(RetargetError):
    """An array or recording given to a mapping has the wrong shape, joints or non-finite values."""


class RecordingError(InputError):
    """A recording file (CSV / NPZ) cannot be read or does not match the hand."""


class TruncatedRecordError(RecordingError):
    """A binary recording ends inside a record, at byte ``offset`` (a file a crash cut off);
    readers catch it to keep what came before."""

    def __init__(self, offset: int) -> None:
        super().__init__(f"the file ends inside a record at byte {offset}")
        self.offset = offset


class CalibrationError(RetargetError):
    """Calibration poses or a calibration file are unusable (missing pose, zero range, wrong hand)."""


class XmlImportError(RetargetError):
    """A hand-model XML file in the paper authors' format is malformed."""


class OutputError(RetargetError):
    """An output file cannot be written (folder missing, not writable, a folder, or an input)."""


class MappingError(RetargetError):
    """A mapping cannot be built for this master / slave pair (unknown method, missing table)."""


class PoseFileError(InputError):
    """A wrist-pose file cannot be read: missing columns, bad numbers, NaN, bad quaternions."""


class ArmError(RetargetError):
    """An arm-following setup is unusable: not an arm, not a hand, bad calibration file."""


class ViewerError(RetargetError):
    """The viewer cannot start or write: port in use, bad host or port, bad output file."""


class TeleopError(RetargetError):
    """A live-loop setting is unusable: unknown source spec, bad rate, bad safety option."""


class LayoutError(TeleopError):
    """A device layout file (TOML) is malformed or does not fit the hand."""


class SourceError(TeleopError):
    """A source cannot be opened or read (missing file, serial port, bad address)."""


class GloveCalibrationError(TeleopError):
    """A CyberGlove raw-to-angle calibration file is malformed."""


class DeviceDataError(InputError):
    """A device recording (text columns of a glove) cannot be read."""


class MessageError(InputError):
    """A network message that is dropped; ``reason`` is one of
    :data:`retarget.teleop.devices.messages.MALFORMED_REASONS`."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


def close_matches(word: str, choices: Iterable[str], n: int = 3) -> str:
    """Return a ``did you mean ...?`` clause for ``word`` among ``choices``, or an empty string."""
    found = difflib.get_close_matches(word, list(choices), n=n, cutoff=0.5)
    if not found:
        return ""
    return " (did you mean " + " or ".join(repr(f) for f in found) + "?)"


def choice_list(choices: Iterable[str], limit: int = 40) -> str:
    """Format valid choices for an error message, truncated after ``limit`` entries."""
    items = list(choices)
    text = ", ".join(items[:limit])
    if len(items) > limit:
        text += f", ... ({len(items)} in all)"
    return text
