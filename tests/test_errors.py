"""One error hierarchy: every error class lives in retarget.errors, under RetargetError, and is
exported from retarget."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import retarget
import retarget.errors as errors

PACKAGE = Path(retarget.__file__).resolve().parent


def test_every_error_class_is_a_retarget_error_and_exported() -> None:
    classes = [
        c for _, c in inspect.getmembers(errors, inspect.isclass) if c.__module__ == errors.__name__
    ]
    assert len(classes) >= 15
    for cls in classes:
        assert issubclass(cls, errors.RetargetError), cls
        assert getattr(retarget, cls.__name__) is cls, cls.__name__
        assert cls.__name__ in retarget.__all__


def test_no_module_but_errors_defines_an_exception() -> None:
    """An exception class defined anywhere else would be a second owner of errors. The hand
    tracker (retarget/tracker/mediapipe_hands.py) is a standalone program run under another
    Python that imports nothing of retarget: its one error class stays its own."""
    offenders = []
    for path in PACKAGE.rglob("*.py"):
        if path.name == "errors.py" and path.parent == PACKAGE:
            continue
        if path.parent == PACKAGE / "tracker":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ClassDef):
                bases = {getattr(b, "id", getattr(b, "attr", "")) for b in node.bases}
                if any(b.endswith(("Error", "Exception")) for b in bases):
                    offenders.append(f"{path.relative_to(PACKAGE)}:{node.lineno} {node.name}")
    assert offenders == []


def test_message_error_is_an_input_error() -> None:
    exc = errors.MessageError("oversized", "70000 bytes > limit 65536")
    assert isinstance(exc, errors.InputError) and exc.reason == "oversized"
    assert str(exc) == "oversized: 70000 bytes > limit 65536"
