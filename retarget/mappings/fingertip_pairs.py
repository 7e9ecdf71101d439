"""Which master fingertip drives which slave fingertip, at what scale, for any pair of hands.

The fingertip mapping was written for a human master: the slave descriptor's ``[fingertip]
map`` says which human finger drives each of its fingertip keys, ``[fingertip] scale`` how much
bigger it is than a human hand. Any hand can be the master as well:

- **roles** (:func:`fingertip_roles`): every fingertip key of a hand plays a human finger
  (thumb, index, middle, ring, pinkie): the human finger its own ``[fingertip] map`` assigns
  to it (sdh8: ``f1`` plays the index, ``f2`` the ring finger), else the key's own name when it
  names a human finger, else the finger the hand analysis (:mod:`retarget.model.analysis`)
  finds the key's frame on (the thumb by opposition, the others in order across the palm).
- **correspondence** (:func:`correspondence`): an explicit ``fingers`` option (master key ->
  slave key) wins. Otherwise, when every human finger of the slave's ``[fingertip] map`` is a
  fingertip key of the master (a human master, or a robot whose keys are named like fingers)
  that map is used as it is (the paper's assignment). Otherwise by role: thumb to thumb, then
  the other fingers in order across the palm (index first), pairing as many as the smaller hand
  has, keeping the order and, among such pairings, the one with the most equal roles (then the
  smallest role distance). A hand to itself or its mirror pairs every key with itself.
- **scale** (:func:`pair_scale`): each hand's size relative to a human hand is its
  ``[fingertip] scale`` (a hand without that table: 1 when its fingertip keys are the five human
  fingers, the human model itself, else the paper's 1.5); master -> slave is the ratio
  ``size(slave) / size(master)``, so human -> A -> B scales as human -> B, a human master gets
  the slave's scale as before and a hand to itself or its mirror gets exactly 1.
- **rotation** (:func:`pair_rotation`): ``R_S D R_M^T`` from the descriptors' ``rotation_rpy``
  (human hand frame -> palm frame, identity by the convention) with ``D`` the left/right mirror
  of the palm's y axis when exactly one hand is a left hand (a side-less hand has its thumb at
  +y, as a right hand).
- **identity** (:func:`identity_order`): a hand to itself or to its mirror (the same joints
  whose fingertips, by forward kinematics, coincide or mirror each other at the origin and at
  seeded random poses) with the identity correspondence, scale 1 and no extra rotation.
  There the fingertip problem's exact optimum is known: the master's own joint values put
  every slave fingertip exactly on its target (zero residual), so the mapping returns them
  instead of an iterative IK that stops within a tolerance and, on a redundant hand, may pick
  other joints reaching the same tips.

Positions are in metres in the palm frames of the hand frame convention.
"""

from __future__ import annotations

import itertools
import weakref
from collections.abc import Mapping as MappingABC
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from retarget.errors import MappingError, choice_list
from retarget.model.analysis import HandAnalysis, analyse_source
from retarget.model.descriptor import HUMAN_FINGERS
from retarget.model.hand import Hand
from retarget.model.kinematics import HandKinematics
from retarget.model.mirror import S as MIRROR_XZ
from retarget.transforms import rpy_matrix

FloatArray = NDArray[np.float64]

#: the paper's human -> robot fingertip scale, for a robot without ``[fingertip] scale``
DEFAULT_SCALE = 1.5
_SAME_TIPS_M = 1e-9  # [m]: fingertips this close (or mirrored) are the same kinematics
_RANK = {finger: k for k, finger in enumerate(HUMAN_FINGERS)}

_ANALYSES: weakref.WeakKeyDictionary[Hand, HandAnalysis] = weakref.WeakKeyDictionary()


def _analysis(hand: Hand) -> HandAnalysis:
    if hand not in _ANALYSES:
        origin = dict(zip(hand.joint_names, (float(v) for v in hand.origin)))
        _ANALYSES[hand] = analyse_source(hand.source, hand.name, origin=origin)
    return _ANALYSES[hand]


def _analysed_roles(hand: Hand, keys: Sequence[str]) -> dict[str, str]:
    """Roles of ``keys`` from the hand analysis: the finger whose moving joints carry the key's
    frame (keys on no analysed finger are left out)."""
    analysis = _analysis(hand)
    model = hand.model
    roles: dict[str, str] = {}
    for key in keys:
        frame = model.frames[model.getFrameId(hand.fingertip_frames[key])]
        joint = int(frame.parentJoint)
        chain = set()
        while joint > 0:
            chain.add(model.names[joint])
            joint = int(model.parents[joint])
        for finger in analysis.fingers:
            if chain & set(finger.joints) and finger.name in _RANK:
                roles[key] = finger.name
                break
    return roles


def fingertip_roles(hand: Hand) -> dict[str, str]:
    """Fingertip key -> the human finger it plays (see the module docstring), in the order of
    the hand's fingertip keys; keys no rule assigns are left out."""
    keys = tuple(hand.fingertip_frames)
    spec = hand.descriptor.fingertip
    roles: dict[str, str] = {}
    if spec is not None:
        for finger, key in spec.map.items():
            if key in hand.fingertip_frames and finger in _RANK:
                roles[key] = finger
    taken = set(roles.values())
    for key in keys:
        if key not in roles and key in _RANK and key not in taken:
            roles[key] = key
            taken.add(key)
    missing = [k for k in keys if k not in roles]
    if missing:
        for key, finger in _analysed_roles(hand, missing).items():
            if finger not in taken:
                roles[key] = finger
                taken.add(finger)
    return {k: roles[k] for k in keys if k in roles}


def _ordered(roles: MappingABC[str, str]) -> list[str]:
    """Non-thumb keys in order across the palm (by role: index, middle, ring, pinkie)."""
    return sorted((k for k, r in roles.items() if r != "thumb"), key=lambda k: _RANK[roles[k]])


def _pair_in_order(
    master: list[str],
    slave: list[str],
    m_roles: MappingABC[str, str],
    s_roles: MappingABC[str, str],
) -> list[tuple[str, str]]:
    """Order-keeping pairs of as many keys as the shorter list has: the most equal roles, then
    the smallest role distance, then the first such choice."""
    short, long_, swap = (
        (master, slave, False) if len(master) <= len(slave) else (slave, master, True)
    )
    best: tuple[int, int] | None = None
    chosen: list[tuple[str, str]] = []
    for subset in itertools.combinations(long_, len(short)):
        pairs = [(b, a) if swap else (a, b) for a, b in zip(short, subset)]
        equal = sum(m_roles[a] == s_roles[b] for a, b in pairs)
        distance = sum(abs(_RANK[m_roles[a]] - _RANK[s_roles[b]]) for a, b in pairs)
        score = (-equal, distance)
        if best is None or score < best:
            best, chosen = score, pairs
    return chosen


def _check(master: Hand, slave: Hand, pairs: MappingABC[str, str], where: str) -> None:
    for source, target in pairs.items():
        if source not in master.fingertip_frames:
            raise MappingError(
                f"fingertip mapping {master.name!r} -> {slave.name!r}: the master has no "
                f"fingertip {source!r} ({where} uses it); master fingertips: "
                f"{choice_list(master.fingertip_frames) or '(none)'}"
            )
        if target not in slave.fingertip_frames:
            raise MappingError(
                f"{where}: {target!r} is not a fingertip of {slave.name!r}; fingertips: "
                f"{choice_list(slave.fingertip_frames) or '(none)'}"
            )
    if len(set(pairs.values())) != len(pairs):
        raise MappingError(f"{where}: two master fingertips drive the same slave fingertip")


def correspondence(
    master: Hand, slave: Hand, fingers: MappingABC[str, str] | None = None
) -> dict[str, str]:
    """Master fingertip key -> slave fingertip key (see the module docstring); a
    :class:`MappingError` names what is missing or wrong."""
    if not slave.fingertip_frames:
        raise MappingError(
            f"fingertip mapping onto {slave.name!r}: hand {slave.name!r} has no fingertip "
            "frames; name them in its descriptor's [frames.fingertips] and map human fingers "
            "to them in [fingertip] map"
        )
    if not master.fingertip_frames:
        raise MappingError(
            f"fingertip mapping from {master.name!r}: hand {master.name!r} has no fingertip "
            "frames; name them in its descriptor's [frames.fingertips]"
        )
    if fingers is not None:
        pairs = dict(fingers)
        where = "fingers="
        if not pairs:
            raise MappingError("fingers=: an empty correspondence; give master key -> slave key")
        for source in pairs:
            if source not in master.fingertip_frames:
                kind = "a human finger" if master.name.startswith("human") else "a fingertip"
                raise MappingError(
                    f"{where}: {source!r} is not {kind} of the master {master.name!r}; its "
                    f"fingertips: {choice_list(master.fingertip_frames)}"
                )
        _check(master, slave, pairs, where)
        return pairs
    spec = slave.descriptor.fingertip
    if spec is not None and spec.map:
        given = dict(spec.map)
        where = f"hand {slave.name!r} [fingertip] map"
    else:
        given = {f: f for f in HUMAN_FINGERS if f in slave.fingertip_frames}
        where = f"hand {slave.name!r} (no [fingertip] map: fingertips named like human fingers)"
    if given and all(f in master.fingertip_frames for f in given):
        _check(master, slave, given, where)
        return given
    m_roles, s_roles = fingertip_roles(master), fingertip_roles(slave)
    pairs = {}
    if "thumb" in m_roles.values() and "thumb" in s_roles.values():
        pairs[next(k for k, r in m_roles.items() if r == "thumb")] = next(
            k for k, r in s_roles.items() if r == "thumb"
        )
        rest_m, rest_s = _ordered(m_roles), _ordered(s_roles)
    else:  # a thumb on one side only counts as its first finger
        rank = lambda roles: sorted(roles, key=lambda k: _RANK[roles[k]])  # noqa: E731
        rest_m, rest_s = rank(m_roles), rank(s_roles)
    pairs.update(_pair_in_order(rest_m, rest_s, m_roles, s_roles))
    if not pairs:
        raise MappingError(
            f"fingertip mapping {master.name!r} -> {slave.name!r}: no fingertip plays a finger "
            f"on both hands (master fingertips: {choice_list(master.fingertip_frames)}; slave "
            f"fingertips: {choice_list(slave.fingertip_frames)}); give fingers= (master key -> "
            "slave key)"
        )
    _check(master, slave, pairs, "the fingertips' roles")
    return pairs


def hand_size(hand: Hand) -> float:
    """The hand's size relative to a human hand (its human -> hand fingertip scale): the
    descriptor's ``[fingertip] scale``; without that table 1 for a hand whose fingertips are
    the five human fingers (the human model), else :data:`DEFAULT_SCALE`."""
    spec = hand.descriptor.fingertip
    if spec is not None:
        return float(spec.scale)
    if set(HUMAN_FINGERS) <= set(hand.fingertip_frames):
        return 1.0
    return DEFAULT_SCALE


def pair_scale(master: Hand, slave: Hand) -> float:
    """Master -> slave fingertip scale: ``hand_size(slave) / hand_size(master)`` (exactly 1
    for a hand to itself or its mirror)."""
    return hand_size(slave) / hand_size(master)


def _rotation(hand: Hand) -> FloatArray:
    spec = hand.descriptor.fingertip
    rpy = spec.rotation_rpy if spec is not None else (0.0, 0.0, 0.0)
    if not any(rpy):
        return np.eye(3)
    return np.asarray(rpy_matrix(np.asarray(rpy, dtype=float)))


def mirrored(master: Hand, slave: Hand) -> bool:
    """True when exactly one of the two hands is a left hand: its palm frame's +y points away
    from the thumb, while a right hand's and a side-less hand's (grippers, the SDH: +y toward
    the thumb by the convention) point toward it."""
    return (master.side == "left") != (slave.side == "left")


def pair_rotation(
    master: Hand, slave: Hand, rotation_rpy: Sequence[float] | None = None
) -> FloatArray:
    """Master palm frame -> slave palm frame (3, 3): ``R_S D R_M^T`` (see the module
    docstring), or ``rotation_rpy`` [rad] given for the pair, times ``D``."""
    mirror = MIRROR_XZ if mirrored(master, slave) else np.eye(3)
    if rotation_rpy is not None:
        return np.asarray(rpy_matrix(np.asarray(rotation_rpy, dtype=float))) @ mirror
    rotation = _rotation(slave) @ mirror @ _rotation(master).T
    if np.allclose(rotation, mirror, rtol=0.0, atol=1e-12):
        return mirror.copy()  # the same rotation on both sides: exactly the mirror
    return np.asarray(rotation)


def identity_order(
    master: Hand, slave: Hand, pairs: MappingABC[str, str], gain: FloatArray
) -> NDArray[np.int_] | None:
    """For a hand to itself or its mirror (see the module docstring): the master joint index
    of every slave joint, so ``q_slave = q_master[..., order]``; None for any other pair.
    ``gain`` (3, 3) is the pair's ``scale * rotation``."""
    if set(master.joint_names) != set(slave.joint_names) or any(k != v for k, v in pairs.items()):
        return None
    if set(pairs) != set(slave.fingertip_frames):
        return None
    mirror = MIRROR_XZ if mirrored(master, slave) else np.eye(3)
    if not np.array_equal(gain, mirror):
        return None
    order = np.array([master.joint_names.index(j) for j in slave.joint_names], dtype=int)
    if not (
        np.array_equal(master.lower[order], slave.lower)
        and np.array_equal(master.upper[order], slave.upper)
    ):
        return None
    rng = np.random.default_rng(0)
    q = np.vstack([master.origin, rng.uniform(master.lower, master.upper, size=(3, master.n))])
    keys = list(pairs)
    tips_m = HandKinematics(master).tip_positions(q, keys) @ mirror
    tips_s = HandKinematics(slave).tip_positions(q[:, order], keys)
    if not np.allclose(tips_m, tips_s, rtol=0.0, atol=_SAME_TIPS_M):
        return None
    return order
