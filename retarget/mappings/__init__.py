"""The mappings layer: master -> slave mappings behind one interface.

It owns the interface (:class:`~retarget.mappings.base.Mapping`), each method's typed options
(:mod:`.options`), the method registry and ``retarget.mapping`` (:mod:`.factory`), the
paper's subspace mapping (:mod:`.subspace`), the joint baseline and its tables (:mod:`.joint`,
:mod:`.joint_table`), the fingertip baseline (:mod:`.fingertip`), its mink IK tasks and QP
(:mod:`.ik_tasks`), the geometric mapping and its pose tables (:mod:`.geometric`), hand
frames from tracked keypoints (:mod:`.keypoints`), tracker and data-set keypoint layouts
(:mod:`.keypoint_layouts`) and the fit of the human model's joint angles to keypoints
(:mod:`.keypoint_fit`), through which every method takes keypoints.

May import: :mod:`retarget.model`, :mod:`retarget.io` and the base modules.
"""

from __future__ import annotations

from retarget.mappings.base import Mapping, MappingResult
from retarget.mappings.factory import METHODS, Method, mapping, mapping_class, method_named
from retarget.mappings.keypoint_fit import KeypointFit, KeypointFitOptions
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
    "KeypointFit",
    "KeypointFitOptions",
    "Mapping",
    "MappingResult",
    "Method",
    "SubspaceOptions",
    "mapping",
    "mapping_class",
    "method_named",
]
