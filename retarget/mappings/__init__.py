"""The mappings layer: master -> slave mappings behind one interface.

It owns the interface (:class:`~retarget.mappings.base.Mapping`), each method's typed options
(:mod:`.options`), the method registry and ``retarget.mapping`` (:mod:`.factory`), the
paper's subspace mapping (:mod:`.subspace`), the joint baseline and its tables (:mod:`.joint`,
:mod:`.joint_table`), the fingertip baseline (:mod:`.fingertip`), its mink IK tasks and QP
(:mod:`.ik_tasks`), the geometric mapping and its pose tables (:mod:`.geometric`) and hand
frames from tracked keypoints (:mod:`.keypoints`).

May import: :mod:`retarget.model`, :mod:`retarget.io` and the base modules.
"""

from __future__ import annotations

from retarget.mappings.base import Mapping, MappingResult
from retarget.mappings.factory import METHODS, Method, mapping, mapping_class, method_named
from retarget.mappings.options import (
    FingertipIKOptions,
    FingertipOptions,
    GeometricOptions,
    JointOptions,
    SubspaceOptions,
)

__all__ = [
    "METHODS",
    "FingertipIKOptions",
    "FingertipOptions",
    "GeometricOptions",
    "JointOptions",
    "Mapping",
    "MappingResult",
    "Method",
    "SubspaceOptions",
    "mapping",
    "mapping_class",
    "method_named",
]
