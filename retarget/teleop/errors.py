"""Errors of the live loop, all under :class:`retarget.errors.RetargetError`.

(They live here while the teleoperation package is young; they can move to
:mod:`retarget.errors` without changing their names.)
"""

from __future__ import annotations

from retarget.errors import InputError, RetargetError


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
