"""``retarget.mapping``: build the mapping of one master -> slave pair by one method.

:data:`METHODS` names every method, its options class (:mod:`retarget.mappings.options`) and
the class that implements it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from retarget.errors import CalibrationError, MappingError, close_matches
from retarget.mappings.base import Mapping
from retarget.mappings.options import (
    FingertipOptions,
    GeometricOptions,
    JointOptions,
    SubspaceOptions,
    resolve_options,
)
from retarget.model.calibration import Calibration
from retarget.model.hand import Hand
from retarget.model.registry import RegistryArg, as_calibration, load_hand


@dataclass(frozen=True)
class Method:
    """A mapping method: its options class and where its implementation lives."""

    name: str
    options_type: type
    implementation: str  # "module:Class"
    summary: str

    def mapping_class(self) -> type[Mapping]:
        """The :class:`~retarget.mappings.base.Mapping` subclass implementing the method."""
        module, _, name = self.implementation.partition(":")
        # deferred on purpose: the fingertip method loads mink, daqp and MuJoCo (about 0.5 s),
        # which a subspace or joint mapping never needs
        cls: type[Mapping] = getattr(importlib.import_module(module), name)
        return cls


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method(
            "subspace",
            SubspaceOptions,
            "retarget.mappings.subspace:SubspaceMapping",
            "the paper's teleoperation subspace (spread, size, curl)",
        ),
        Method(
            "joint",
            JointOptions,
            "retarget.mappings.joint:JointMapping",
            "joint-to-joint copies through a per-pair table (baseline 1)",
        ),
        Method(
            "fingertip",
            FingertipOptions,
            "retarget.mappings.fingertip:FingertipMapping",
            "fingertip positions relative to the palm, solved by IK (baseline 2)",
        ),
        Method(
            "geometric",
            GeometricOptions,
            "retarget.mappings.geometric:GeometricMapping",
            "measured spread, aperture and curl of each hand, through a solved pose table",
        ),
    )
}


def method_named(name: str) -> Method:
    """The :class:`Method` called ``name``; :class:`MappingError` lists the methods."""
    if not isinstance(name, str) or name not in METHODS:
        raise MappingError(
            f"unknown method {name!r}{close_matches(str(name), METHODS)}; methods: "
            f"{', '.join(METHODS)}"
        )
    return METHODS[name]


def mapping_class(name: str) -> type[Mapping]:
    """The :class:`~retarget.mappings.base.Mapping` subclass implementing method ``name``."""
    return method_named(name).mapping_class()


def mapping(
    master: str | Hand,
    slave: str | Hand,
    method: str = "subspace",
    calibration: Calibration | str | Path | None = None,
    registry: RegistryArg = None,
    options: object | None = None,
    **keywords: Any,
) -> Mapping:
    """A callable mapping master joint values (n_master,) or (T, n_master) to the slave's.

    ``method`` is one of :data:`METHODS`; ``calibration`` (a
    :class:`~retarget.model.calibration.Calibration` or a file) applies to the hand it names
    (master or slave); ``options`` is an instance of the method's options class
    (:mod:`retarget.mappings.options`), and ``keywords`` set single options on top of it
    (checked: an unknown or invalid option is a :class:`MappingError` listing the valid ones).
    """
    chosen = method_named(method)
    resolved: object = resolve_options(chosen.options_type, options, keywords, chosen.name)
    cal = as_calibration(calibration)
    if cal is not None and chosen.name != "subspace":
        raise MappingError(
            f"a calibration sets the subspace origin and delta, which only the subspace method "
            f"uses; the {chosen.name!r} method would ignore it: drop the calibration or use "
            "method 'subspace'"
        )
    hands = [load_hand(h, registry) if isinstance(h, str) else h for h in (master, slave)]
    if cal is not None:
        names = [h.name for h in hands]
        if cal.hand not in names:
            raise CalibrationError(
                f"calibration is for hand {cal.hand!r}, but the mapping is "
                f"{names[0]!r} -> {names[1]!r}"
            )
        hands = [h.with_calibration(cal) if h.name == cal.hand else h for h in hands]
    for role, hand in zip(("master", "slave"), hands):
        if hand.kind != "hand":
            raise MappingError(
                f"{hand.name!r} is an {hand.kind}, not a hand, and cannot be a {role}; an arm "
                "carries a hand (retarget follow --arm ur5 --hand HAND)"
            )
    cls: Any = chosen.mapping_class()
    result: Mapping = cls(hands[0], hands[1], resolved)
    return result
