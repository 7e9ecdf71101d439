"""Master -> slave mappings behind one interface (:class:`retarget.mappings.base.Mapping`).

:data:`METHODS` names every method and the class that implements it (imported on use).
"""

from __future__ import annotations

import importlib

from retarget.errors import MappingError, close_matches

METHODS: dict[str, str] = {
    "subspace": "retarget.mappings.subspace:SubspaceMapping",
    "joint": "retarget.mappings.joint:JointMapping",
    "fingertip": "retarget.mappings.fingertip:FingertipMapping",
}


def mapping_class(method: str) -> type:
    """The :class:`~retarget.mappings.base.Mapping` subclass implementing ``method``."""
    if not isinstance(method, str) or method not in METHODS:
        raise MappingError(
            f"unknown method {method!r}{close_matches(str(method), METHODS)}; methods: "
            f"{', '.join(METHODS)}"
        )
    module, _, name = METHODS[method].partition(":")
    cls: type = getattr(importlib.import_module(module), name)
    return cls
