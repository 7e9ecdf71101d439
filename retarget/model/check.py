"""Checking a descriptor against the kinematics: ``retarget check HAND`` and every ``add``.

Each finding is one line naming the hand, the field and what would fix it:

- a tag whose sign moves the hand the other way (a ``+`` step from the origin changes the
  spread / aperture opposite to the tag; changes under 0.5 mm over the window are not judged);
- a palm frame off the hand frame convention (fingers not along +z, the thumb on the wrong
  side for the hand's ``side``, fingers not closing toward +x or along the thumb axis), with
  the frame the analysis would use;
- fingertip frames farther from the fingertip the geometry gives than 15 mm or half the
  finger's length, whichever is more (a tip frame left at a finger's base link origin);
- mesh files that cannot be resolved (Pinocchio, MuJoCo and the viewer would miss them).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from retarget.model.analysis import HandAnalysis, analyse_source
from retarget.model.hand import Hand
from retarget.model.resources import resolve_package_uri
from retarget.model.subspace import parse_tag
from retarget.transforms import inverse_transform, matrix_to_rpy, rotation_angle

#: a fingertip frame farther than this (or half its finger) from the geometric tip is reported [m]
TIP_TOLERANCE = 0.015
#: sign changes smaller than this over the judging window are not judged [mm]
SIGN_FLOOR_MM = 0.5


def check_hand(hand: Hand, analysis: HandAnalysis | None = None) -> list[str]:
    """Every disagreement between ``hand``'s descriptor and its kinematics (empty when clean)."""
    if analysis is None:
        origin = dict(zip(hand.joint_names, (float(v) for v in hand.origin)))
        analysis = analyse_source(hand.source, hand.name, origin=origin)
    return [
        *_signs(hand, analysis),
        *_palm(hand, analysis),
        *_fingertips(hand, analysis),
        *_meshes(hand),
    ]


def _signs(hand: Hand, analysis: HandAnalysis) -> list[str]:
    out = []
    for joint, tag in zip(hand.joint_names, hand.tags):
        axis, sign = parse_tag(tag)
        if axis is None:
            continue
        finding = analysis.finding(joint)
        if axis == 0:
            change, what = finding.spread_change_mm, "fingertip spread"
        else:
            change, what = finding.aperture_change_mm, "aperture"
        if abs(change) < SIGN_FLOOR_MM:
            continue
        # size grows with the aperture; curl grows as the aperture shrinks
        grows = change > 0 if axis in (0, 1) else change < 0
        if grows != (sign > 0):
            wanted = tag.lstrip("-") if grows else "-" + tag.lstrip("-")
            out.append(
                f"{hand.name}: joints.{joint} = {tag!r}, but + moves the hand the other way "
                f"({what} {change:+.1f} mm around the origin); the kinematics say {wanted!r}"
            )
    return out


def _palm(hand: Hand, analysis: HandAnalysis) -> list[str]:
    if hand.palm_frame is None or len(analysis.fingers) < 2:
        return []
    T_root_palm, T_root_link = hand.frame_placements(
        hand.origin, [hand.palm_frame, analysis.palm_link]
    )
    T_palm_link = inverse_transform(T_root_palm) @ T_root_link
    bases = np.array([f.base for f in analysis.fingers])
    tips = np.array([f.tip for f in analysis.fingers])
    # analysis frame -> descriptor palm frame
    R_link_analysis = analysis.palm_rotation
    p_link_analysis = np.array(analysis.palm_xyz)
    R = T_palm_link[:3, :3] @ R_link_analysis
    p = T_palm_link[:3, :3] @ p_link_analysis + T_palm_link[:3, 3]
    bases_palm, tips_palm = bases @ R.T + p, tips @ R.T + p
    problems = []
    others = [i for i, f in enumerate(analysis.fingers) if f.name != "thumb"] or list(
        range(len(analysis.fingers))
    )
    pointing = (tips_palm[others] - bases_palm[others]).mean(axis=0)
    if pointing[2] < math.cos(math.radians(45)) * float(np.linalg.norm(pointing)):
        problems.append("the fingers do not point along +z")
    thumb = [i for i, f in enumerate(analysis.fingers) if f.name == "thumb"]
    if thumb and hand.side in ("right", "left") and not analysis.closes_along_thumb:
        y = float((bases_palm[thumb[0]] + tips_palm[thumb[0]])[1] / 2)
        if (y > 0) != (hand.side == "right"):
            where = "+y" if hand.side == "right" else "-y"
            problems.append(f"the thumb is not at {where} for a {hand.side} hand")
    if not analysis.closes_along_thumb:
        x_axis = R[:, 0]  # the analysis' +x (closing side) in the descriptor palm frame
        if x_axis[0] < 0:
            problems.append("the fingers close toward -x (out of the back of the hand)")
    if not problems:
        return []
    angle = math.degrees(rotation_angle(R))
    rpy = [round(v, 4) for v in matrix_to_rpy(R_link_analysis)]
    xyz = [round(v, 4) for v in analysis.palm_xyz]
    return [
        f"{hand.name}: frames.palm is off the hand frame convention ({'; '.join(problems)}); "
        f"the kinematics give a frame {angle:.0f} deg away: palm = {{ parent = "
        f'"{analysis.palm_link}", xyz = {xyz}, rpy = {rpy} }}'
    ]


def _fingertips(hand: Hand, analysis: HandAnalysis) -> list[str]:
    if not analysis.has_geometry or not hand.fingertip_frames:
        return []
    found = [f for f in analysis.fingers if f.from_geometry]
    if not found:
        return []
    links = hand.frame_placements(hand.origin, [f.tip_link for f in found])
    tips = np.array([T[:3, :3] @ np.array(f.tip_xyz) + T[:3, 3] for T, f in zip(links, found)])
    root_palm = hand.frame_placements(hand.origin, [analysis.palm_link])[0]
    bases = np.array([f.base for f in found]) @ analysis.palm_rotation.T + analysis.palm_xyz
    bases = bases @ root_palm[:3, :3].T + root_palm[:3, 3]
    out = []
    for key, frame in hand.fingertip_frames.items():
        position = hand.frame_positions(hand.origin, [frame])[0]
        distances = np.linalg.norm(tips - position, axis=1)
        nearest = int(np.argmin(distances))
        distance = float(distances[nearest])
        length = float(np.linalg.norm(tips[nearest] - bases[nearest]))
        if distance > max(TIP_TOLERANCE, length / 2):
            out.append(
                f"{hand.name}: frames.fingertips.{key} ({frame}) is {1e3 * distance:.0f} mm "
                "from the nearest fingertip on the geometry; place it at the tip (retarget add "
                "does this from the distal link's geometry)"
            )
    return out


def _meshes(hand: Hand) -> list[str]:
    robot = ET.fromstring(hand.source.xml)
    missing = sorted(
        {
            uri
            for mesh in robot.iter("mesh")
            if (uri := mesh.get("filename", ""))
            and resolve_package_uri(uri, hand.source.package_dirs) is None
        }
    )
    if not missing:
        return []
    shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
    return [
        f"{hand.name}: {len(missing)} mesh file(s) cannot be found: {shown}; the viewer and the "
        "collision geometry will miss them (is the package that holds them installed?)"
    ]
