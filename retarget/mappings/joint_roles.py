"""Joint-mapping tables for any pair, generated from the joints' roles.

A hand-written table (``MASTER__SLAVE.toml``) always takes precedence; for a pair without one:

- **the same joints** (a hand to itself, a hand and its mirror, ``human`` and ``human_left``):
  every joint copies itself, gain 1, offset 0, so the mapping is the identity;
- **otherwise, by role** (:func:`joint_roles`, from the hand analysis of
  :mod:`retarget.model.analysis`): each actuated joint gets its finger (thumb, index, middle,
  ...) and its place on it. Along a non-thumb finger: ``abduction`` (the finger's spread joint),
  ``roll`` (a base roll), ``flexion1``, ``flexion2``, ... in order from the palm; along the thumb,
  from its tip: ``thumb_tip`` (the last joint), ``thumb_mcp`` (the one before), ``thumb_base1``,
  ``thumb_base2`` (earlier joints, palm outward). A slave joint copies the master joint with the
  same finger and role: ``q_s = o_s + g (q_m - o_m)`` with ``g = sign * span_s / span_m`` (the
  sign from the two joints' tags: a joint that opens the hand on one side and closes it on the
  other is inverted; span = the joint's range), so the master's origin lands on the slave's.
  Slave joints without a partner stay at the slave's origin.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

from retarget.mappings.joint_table import JointEntry, JointTable
from retarget.model.analysis import HandAnalysis, analyse_source
from retarget.model.hand import Hand
from retarget.model.subspace import parse_tag


@dataclass(frozen=True)
class JointRole:
    """One actuated joint's finger and place on it (see the module docstring)."""

    joint: str
    finger: str
    role: str


_ANALYSES: weakref.WeakKeyDictionary[Hand, HandAnalysis] = weakref.WeakKeyDictionary()


def _analysis(hand: Hand) -> HandAnalysis:
    if hand not in _ANALYSES:
        origin = dict(zip(hand.joint_names, (float(v) for v in hand.origin)))
        _ANALYSES[hand] = analyse_source(hand.source, hand.name, origin=origin)
    return _ANALYSES[hand]


def joint_roles(hand: Hand) -> list[JointRole]:
    """Finger and role of every actuated joint that moves a fingertip (others are left out)."""
    analysis = _analysis(hand)
    roles: list[JointRole] = []
    by_finger: dict[str, list[str]] = {}
    for finding in analysis.joints:
        if finding.role in ("wrist", "still") or finding.finger in ("-", "?"):
            continue
        by_finger.setdefault(finding.finger, []).append(finding.joint)
    for finger, joints in by_finger.items():
        findings = [analysis.finding(j) for j in joints]
        if finger == "thumb":
            n = len(joints)
            for k, f in enumerate(findings):
                if k == n - 1:
                    role = "thumb_tip" if n > 1 else "thumb_mcp"
                elif k == n - 2:
                    role = "thumb_mcp"
                else:
                    role = f"thumb_base{k + 1}"
                roles.append(JointRole(f.joint, finger, role))
            continue
        flexions = 0
        for f in findings:
            if f.role == "spread":
                role = "abduction"
            elif f.role == "roll":
                role = "roll"
            else:
                flexions += 1
                role = f"flexion{flexions}"
            roles.append(JointRole(f.joint, finger, role))
    return roles


def _sign(tag: str) -> float:
    axis, sign = parse_tag(tag)
    return sign if axis is not None else 1.0


def generated_table(master: Hand, slave: Hand) -> JointTable:
    """The joint table for ``master -> slave`` built from the joints (see the module docstring)."""
    if set(master.joint_names) == set(slave.joint_names):
        entries = tuple(JointEntry(slave=j, master=j) for j in slave.joint_names)
        return JointTable(
            master=master.name,
            slave=slave.name,
            entries=entries,
            description="generated: the same joints, each copies itself (identity)",
        )
    master_roles = {(r.finger, r.role): r.joint for r in joint_roles(master)}
    entries_list = []
    for role in joint_roles(slave):
        source = master_roles.get((role.finger, role.role))
        if source is None:
            continue
        i, k = master.joint_names.index(source), slave.joint_names.index(role.joint)
        span_m = float(master.upper[i] - master.lower[i])
        span_s = float(slave.upper[k] - slave.lower[k])
        sign = _sign(master.tags[i]) * _sign(slave.tags[k])
        scale = span_s / span_m if span_m > 0 else 1.0
        offset = float(slave.origin[k]) - sign * scale * float(master.origin[i])
        entries_list.append(
            JointEntry(slave=role.joint, master=source, sign=sign, scale=scale, offset=offset)
        )
    return JointTable(
        master=master.name,
        slave=slave.name,
        entries=tuple(entries_list),
        description="generated from the joints' roles (finger and place on it; "
        "retarget.mappings.joint_roles)",
    )
