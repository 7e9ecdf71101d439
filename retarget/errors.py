"""One exception hierarchy for every error a user can cause.

Every message names what was wrong, where, and what would be accepted. The CLI turns any
:class:`RetargetError` into one line on stderr and exit code 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class RetargetError(Exception):
    """Root of every error raised on bad user input or configuration."""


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


class CalibrationError(RetargetError):
    """Calibration poses or a calibration file are unusable (missing pose, zero range, wrong hand)."""


class XmlImportError(RetargetError):
    """A hand-model XML file in the paper authors' format is malformed."""


class OutputError(RetargetError):
    """An output file cannot be written (folder missing, not writable, a folder, or an input)."""


class MappingError(RetargetError):
    """A mapping cannot be built for this master / slave pair (unknown method, missing table)."""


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
