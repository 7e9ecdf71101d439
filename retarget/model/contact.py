"""Contact measures of a hand on its MuJoCo twin: self-penetration and the pinch gap.

The collision geometry is the URDF's ``<collision>`` elements as the twin compiles them
(:mod:`retarget.model.twin`; MuJoCo treats a mesh as its convex hull). A *link* is a group of
bodies welded together (MuJoCo's ``body_weldid``: a URDF link and the fixed frames hung on
it). Per frame:

* **penetration** [mm]: the deepest overlap between the collision surfaces of two distinct
  links (finger-finger, finger-palm), from MuJoCo's collision detection (``mj_collision``;
  0 when nothing overlaps). Link pairs are skipped when (a) the two links are joined by a
  joint (parent and child: their geometry meets at the joint by construction), or (b) their
  surfaces are closer than :data:`TOUCH_AT_ORIGIN_M` (0.1 mm) at the hand's origin pose
  (overlapping there already, as the Allegro's proximal thumb block and the palm box: the
  model's own simplification, not a pose to avoid). :attr:`ContactGeometry.skipped` lists
  them with the reason.
* **pinch gap** [mm]: the distance between the collision surfaces of the thumb's distal link
  and the nearest opposing fingertip's distal link (``mj_geomDistance``; negative when they
  overlap). Fingertip keys come from the descriptor, ``thumb`` first; the distal link of a
  fingertip is the link its frame hangs on (or the nearest link above it with geometry).

A hand without collision geometry (the human model, the SDH-like hands) has no measures: its
:class:`ContactReport` says "no collision geometry", never zero. The master's pinch distance
(:func:`tip_pinch_distances`) is measured between fingertip frames, since a master (the
human model) has no surfaces.

:class:`HandContacts` holds its own ``MjData`` on a private copy of the twin's model with the
collision margin it was built for (copies are cached per hand and margin and never written
afterwards); it also gives the avoidance constraints of :mod:`retarget.mappings.avoidance`
and the fingertip IK their signed distances and distance Jacobians (:meth:`HandContacts.rows`).
"""

from __future__ import annotations

import copy
import csv
import math
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from retarget.errors import InputError
from retarget.io.files import atomic_path
from retarget.model import native
from retarget.model.kinematics import HandKinematics
from retarget.model.resources import NativeOutput
from retarget.model.twin import mujoco_twin, mujoco_xml

if TYPE_CHECKING:
    from retarget.model.hand import Hand
    from retarget.model.twin import MujocoTwin

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int_]

#: frames deeper than this [mm] count as penetrating in a report
DEFAULT_TOLERANCE_MM = 1.0
#: link pairs closer than this [m] at the origin pose are skipped (touching there already)
TOUCH_AT_ORIGIN_M = 1e-4
#: pinch gaps are computed up to this distance [m] (farther: reported as this)
PINCH_DISTMAX_M = 1.0
NO_GEOMETRY = "no collision geometry"


# --------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class ContactGeometry:
    """Which collision geoms of a hand are checked against which (built once per hand).

    ``link_of_geom`` (ngeom,): each geom's link (its body's weld id); ``link_names``: weld id
    -> the link's name (its root body, a URDF link); ``allowed`` (ngeom, ngeom): the geom
    pairs measured (distinct links, neither skip rule); ``skipped``: (link, link, reason) of
    every skipped link pair that has geometry on both sides; ``tip_geoms``: fingertip key ->
    the geoms of its distal link (empty when it has none); ``thumb``: the thumb key or None.
    """

    link_of_geom: IntArray
    link_names: dict[int, str]
    allowed: NDArray[np.bool_]
    skipped: tuple[tuple[str, str, str], ...]
    tip_geoms: dict[str, IntArray]
    thumb: str | None
    skipped_links: tuple[tuple[int, int], ...] = ()

    @property
    def has_geometry(self) -> bool:
        """True when the hand has collision geoms on at least two links."""
        return bool(self.allowed.any()) or len(set(self.link_of_geom.tolist())) >= 2

    @property
    def pinch_keys(self) -> tuple[str, ...]:
        """The fingertips the thumb can pinch with (those with a distal link with geometry)."""
        if self.thumb is None or not self.tip_geoms.get(self.thumb, np.zeros(0)).size:
            return ()
        return tuple(k for k, g in self.tip_geoms.items() if k != self.thumb and g.size)

    @property
    def can_oppose(self) -> bool:
        """A thumb and at least one other fingertip, all with collision geometry."""
        return bool(self.pinch_keys)


def _distal_geoms(model: mujoco.MjModel, body: int, link_of_geom: IntArray) -> IntArray:
    """Geoms of the link ``body`` hangs on, or of the nearest link above it that has any."""
    weld = int(model.body_weldid[body])
    while True:
        geoms = np.flatnonzero(link_of_geom == weld)
        if geoms.size or weld == 0:
            return geoms.astype(int)
        weld = int(model.body_weldid[int(model.body_parentid[weld])])


def _build_geometry(twin: MujocoTwin) -> ContactGeometry:
    hand, model = twin.hand, twin.model
    ngeom = int(model.ngeom)
    collides = (np.asarray(model.geom_contype) | np.asarray(model.geom_conaffinity)) != 0
    link_of_geom = np.asarray(model.body_weldid)[np.asarray(model.geom_bodyid)].astype(int)
    link_of_geom = np.where(collides, link_of_geom, -1)
    welds = np.asarray(model.body_weldid, dtype=int)
    parents = np.asarray(model.body_parentid, dtype=int)
    link_names = {int(w): model.body(int(w)).name for w in set(welds.tolist())}
    fixed = [b for b in range(1, int(model.nbody)) if welds[b] == 0]
    if fixed:  # the root link, welded to the world body: name it, not "world"
        link_names[0] = model.body(fixed[0]).name

    def joined(a: int, b: int) -> bool:
        return bool(welds[parents[a]] == b or welds[parents[b]] == a) and a != b

    allowed = np.zeros((ngeom, ngeom), dtype=bool)
    for g1 in range(ngeom):
        for g2 in range(g1 + 1, ngeom):
            a, b = int(link_of_geom[g1]), int(link_of_geom[g2])
            if a < 0 or b < 0 or a == b:
                continue
            pair_ok = bool(model.geom_contype[g1] & model.geom_conaffinity[g2]) or bool(
                model.geom_contype[g2] & model.geom_conaffinity[g1]
            )
            if pair_ok and not joined(a, b):
                allowed[g1, g2] = allowed[g2, g1] = True
    skipped: dict[tuple[int, int], str] = {}
    for g1, g2 in zip(*np.nonzero(np.triu(~allowed, 1))):
        a, b = sorted((int(link_of_geom[g1]), int(link_of_geom[g2])))
        if a >= 0 and a != b and joined(a, b):
            skipped[(a, b)] = "joined by a joint"
    # pairs already touching at the origin pose
    probe = copy.copy(model)
    probe.geom_margin[:] = TOUCH_AT_ORIGIN_M
    data = mujoco.MjData(probe)
    twin.qpos(hand.origin, out=data.qpos)
    mujoco.mj_kinematics(probe, data)
    mujoco.mj_collision(probe, data)
    ncon = int(data.ncon)
    if ncon:
        geoms = np.asarray(data.contact.geom[:ncon], dtype=int)
        dist = np.asarray(data.contact.dist[:ncon], dtype=float)
        for (g1, g2), d in zip(geoms, dist):
            if allowed[g1, g2] and d < TOUCH_AT_ORIGIN_M:
                a, b = int(link_of_geom[g1]), int(link_of_geom[g2])
                both = (link_of_geom[:, None] == a) & (link_of_geom[None, :] == b)
                allowed[both | both.T] = False
                skipped[tuple(sorted((a, b)))] = "touching at the origin pose"  # type: ignore[index]
    keys = list(hand.fingertip_frames)
    thumb = "thumb" if "thumb" in keys else None
    ordered = ([thumb] if thumb else []) + [k for k in keys if k != thumb]
    tip_geoms = {
        k: _distal_geoms(model, twin.body(hand.fingertip_frames[k]), link_of_geom) for k in ordered
    }
    return ContactGeometry(
        link_of_geom=link_of_geom,
        link_names=link_names,
        allowed=allowed,
        skipped=tuple(
            (link_names[a], link_names[b], why) for (a, b), why in sorted(skipped.items())
        ),
        tip_geoms=tip_geoms,
        thumb=thumb,
        skipped_links=tuple(sorted(skipped)),
    )


_GEOMETRY: weakref.WeakKeyDictionary[Hand, ContactGeometry] = weakref.WeakKeyDictionary()
_MODELS: weakref.WeakKeyDictionary[Hand, dict[float, mujoco.MjModel]] = weakref.WeakKeyDictionary()


def contact_geometry(hand: Hand) -> ContactGeometry:
    """The :class:`ContactGeometry` of ``hand`` (built once per hand object)."""
    if hand not in _GEOMETRY:
        _GEOMETRY[hand] = _build_geometry(mujoco_twin(hand))
    return _GEOMETRY[hand]


def _contact_model(hand: Hand, margin: float) -> mujoco.MjModel:
    """The twin's model for contact queries (cached; never written after it is made): every
    geom with collision ``margin`` [m] and the skipped link pairs excluded (MuJoCo then never
    computes them), compiled from the twin's own text; should that not give the twin's
    layout, a copy of the twin's model with the margin (skipped pairs are filtered anyway)."""
    models = _MODELS.setdefault(hand, {})
    if margin not in models:
        twin = mujoco_twin(hand)
        models[margin] = _excluding_model(twin, contact_geometry(hand), margin)
    return models[margin]


def _excluding_model(twin: MujocoTwin, geometry: ContactGeometry, margin: float) -> mujoco.MjModel:
    base = twin.model
    welds = np.asarray(base.body_weldid, dtype=int)
    with_geoms = set(np.asarray(base.geom_bodyid, dtype=int).tolist())
    excludes = [
        (base.body(b1).name, base.body(b2).name)
        for a, b in geometry.skipped_links
        for b1 in (int(x) for x in np.flatnonzero(welds == a))
        for b2 in (int(x) for x in np.flatnonzero(welds == b))
        if b1 in with_geoms and b2 in with_geoms
    ]
    model = contact_model(
        mujoco_xml(twin.hand.source.xml, twin.hand.source.package_dirs), excludes, margin
    )
    if model is None or not same_layout(model, base):  # pragma: no cover - the same text
        model = copy.copy(base)
        model.geom_margin[:] = margin
    return model


def same_layout(model: mujoco.MjModel, base: mujoco.MjModel, extra_geoms: int = 0) -> bool:
    """True when ``model`` has the bodies, joints and qpos addresses of ``base`` and its
    geoms in the same order (with ``extra_geoms``, world geoms added: ``base``'s geoms by
    name, the added ones first)."""
    if not (
        model.nq == base.nq
        and model.nbody == base.nbody
        and model.ngeom == base.ngeom + extra_geoms
        and np.array_equal(model.jnt_qposadr, base.jnt_qposadr)
    ):
        return False
    names = [model.geom(g).name for g in range(model.ngeom)]
    wanted = [base.geom(g).name for g in range(base.ngeom)]
    return names == wanted if not extra_geoms else names[extra_geoms:] == wanted


def contact_model(
    mujoco_text: str,
    excludes: Sequence[tuple[str, str]],
    margin: float,
    edit: Callable[[mujoco.MjSpec], None] | None = None,
) -> mujoco.MjModel | None:
    """Compile a MuJoCo model text (:func:`~retarget.model.twin.mujoco_xml`) for contact
    queries: body pairs ``excludes`` never collide (MuJoCo skips them), every geom has the
    collision ``margin`` [m], ``edit`` may add geoms (obstacles) to the spec first. None when
    MuJoCo refuses it (what it printed is captured)."""
    try:
        with NativeOutput():
            spec = mujoco.MjSpec.from_string(mujoco_text)
            if edit is not None:
                edit(spec)
            for a, b in excludes:
                spec.add_exclude(bodyname1=a, bodyname2=b)
            for geom in spec.geoms:
                geom.margin = margin
            return spec.compile()
    except (ValueError, RuntimeError):
        return None


# --------------------------------------------------------------------------- queries
@dataclass
class Contacts:
    """Measured contacts of one configuration (arrays of the pairs kept, closest first per
    call, not sorted): ``geoms`` (k, 2), ``dist`` (k,) signed surface distance [m] (< 0:
    overlap), ``normal`` (k, 3) from the first geom to the second, ``pos`` (k, 3) midpoint [m]."""

    geoms: IntArray
    dist: FloatArray
    normal: FloatArray
    pos: FloatArray

    def __len__(self) -> int:
        return int(self.dist.size)


#: geom pairs the compiled rows hold (more: the Python code computes them)
_COMPILED_PAIRS = 64
#: the compiled rows function, its arguments after the contacts and offsets, and the
#: distance and row buffers it writes
_CompiledRows = tuple[Callable[..., int], tuple[Any, ...], FloatArray, FloatArray]
_offsets: tuple[int, int, int] | None = None


def _contact_offsets(data: mujoco.MjData) -> tuple[int, int, int]:
    """Byte offsets of ``pos``, ``frame`` and ``geom`` from ``dist`` in MuJoCo's
    ``mjContact`` (read once from the binding's views of a data with contacts)."""
    global _offsets
    if _offsets is None:
        contact = data.contact
        base = contact.dist.ctypes.data
        _offsets = (
            contact.pos.ctypes.data - base,
            contact.frame.ctypes.data - base,
            contact.geom.ctypes.data - base,
        )
    return _offsets


class ContactQuery:
    """Contact queries on a MuJoCo model made for them (:func:`contact_model`), with its own
    ``MjData`` (not shared between threads).

    ``margin`` [m]: contacts are reported for surfaces closer than it (0: overlaps and
    touches only; avoidance constraints use a detection distance; the model's geoms must
    have it as their margin). ``allowed`` (ngeom, ngeom): geom pairs to report, None for
    all the model reports (its excludes, contype and affinity, and MuJoCo's own rules: no
    two bodies welded together, no parent and child unless one is welded to the world).
    """

    def __init__(
        self, model: mujoco.MjModel, margin: float, allowed: NDArray[np.bool_] | None = None
    ) -> None:
        if not (math.isfinite(margin) and margin >= 0):
            raise InputError(f"contact margin must be a finite distance >= 0 [m], got {margin!r}")
        self.margin = float(margin)
        self.model = model
        self.data = mujoco.MjData(model)
        self._fromto = np.zeros(6)
        self._jac1 = np.zeros((3, model.nv))
        self._jac2 = np.zeros((3, model.nv))
        self._bodies = np.asarray(model.geom_bodyid, dtype=int)
        self._ngeom = int(model.ngeom)
        self._jacs = np.zeros((16, 2, 3, model.nv))
        self._allowed_rows: list[list[bool]] | None = (
            None if allowed is None else np.asarray(allowed, dtype=bool).tolist()
        )
        #: contacts at or beyond this signed distance are not reported
        self._limit = self.margin if self.margin > 0 else 1e-12
        self._empty = Contacts(
            np.zeros((0, 2), int), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
        )
        self._compiled: _CompiledRows | None = None
        self._compiled_tried = False

    # ----------------------------------------------------------------- state
    def update_qpos(self, qpos: ArrayLike, jacobians: bool = False) -> None:
        """Forward kinematics at a full ``qpos`` (nq,) of the model."""
        self.data.qpos[:] = qpos
        self._kinematics(jacobians)

    def _kinematics(self, jacobians: bool) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        if jacobians:
            mujoco.mj_comPos(self.model, self.data)  # cdof, for mj_jac

    # ----------------------------------------------------------------- measures
    def contacts(self, closest: bool = False) -> Contacts:
        """The measured pairs closer than :attr:`margin` at the current configuration; with
        ``closest``, only the closest contact of each geom pair (MuJoCo reports up to four
        for two boxes)."""
        model, data = self.model, self.data
        mujoco.mj_collision(model, data)
        ncon = data.ncon
        if not ncon:
            return self._empty
        contact = data.contact
        # a few dozen contacts at most: plain lists beat a chain of small numpy calls
        dist = contact.dist.tolist()
        geoms = contact.geom.tolist()
        limit, allowed = self._limit, self._allowed_rows
        best: dict[tuple[int, int], int] = {}
        index: list[int] = []
        for i in range(ncon):
            d = dist[i]
            if d >= limit:
                continue
            a, b = geoms[i]
            if allowed is not None and not allowed[a][b]:
                continue
            if not closest:
                index.append(i)
                continue
            j = best.get((a, b))
            if j is None or d < dist[j]:
                best[(a, b)] = i
        if closest:
            index = list(best.values())
        if not index:
            return self._empty
        return Contacts(
            geoms=np.array([geoms[i] for i in index], dtype=int),
            dist=np.array([dist[i] for i in index]),
            normal=contact.frame[index, :3],
            pos=contact.pos[index],
        )

    def min_distance(self) -> float:
        """The smallest signed surface distance [m] of the measured pairs closer than
        :attr:`margin` at the current configuration (inf when none is)."""
        model, data = self.model, self.data
        mujoco.mj_collision(model, data)
        if not data.ncon:
            return math.inf
        dist = data.contact.dist
        if self._allowed_rows is None:
            return float(dist.min()) if float(dist.min()) < self._limit else math.inf
        found = self.contacts()
        return float(found.dist.min()) if len(found) else math.inf

    def distance_row(
        self, geoms: tuple[int, int], p1: FloatArray, p2: FloatArray, normal: FloatArray
    ) -> FloatArray:
        """d(signed distance)/d(qpos) (nv,) of a pair of geoms at points ``p1`` (on the first)
        and ``p2`` (on the second), ``normal`` from the first toward the second."""
        model, data = self.model, self.data
        mujoco.mj_jac(model, data, self._jac1, None, p1, int(self._bodies[geoms[0]]))
        mujoco.mj_jac(model, data, self._jac2, None, p2, int(self._bodies[geoms[1]]))
        return np.asarray(normal @ (self._jac2 - self._jac1))

    def rows(
        self, found: Contacts | None = None, closest: bool = True
    ) -> tuple[FloatArray, FloatArray]:
        """(signed distances (k,) [m], their Jacobians (k, nv) w.r.t. ``qpos``) of the pairs
        closer than :attr:`margin`, the closest contact of each geom pair unless ``closest``
        is False (the configuration updated with ``jacobians=True``).

        A contact's row is ``n . (J(p2) - J(p1))``: the point Jacobians (``mj_jac``) at
        ``p1 = pos - dist/2 n`` on the first geom and ``p2 = pos + dist/2 n`` on the second."""
        if found is None and closest:
            compiled = self._compiled_rows()
            if compiled is not None:
                return compiled
        found = self.contacts(closest) if found is None else found
        k = len(found)
        nv = self.model.nv
        if not k:
            return np.zeros(0), np.zeros((0, nv))
        if self._jacs.shape[0] < k:
            self._jacs = np.zeros((2 * k, 2, 3, nv))
        model, data, jacs = self.model, self.data, self._jacs
        n = found.normal
        half = (0.5 * found.dist)[:, None] * n
        p1, p2 = found.pos - half, found.pos + half
        bodies = self._bodies[found.geoms].tolist()
        for i, (b1, b2) in enumerate(bodies):
            mujoco.mj_jac(model, data, jacs[i, 0], None, p1[i], b1)
            mujoco.mj_jac(model, data, jacs[i, 1], None, p2[i], b2)
        difference = jacs[:k, 1] - jacs[:k, 0]
        # n . difference term by term, left to right (the compiled rows' order, bit for bit)
        rows = n[:, 0:1] * difference[:, 0] + n[:, 1:2] * difference[:, 1]
        rows += n[:, 2:3] * difference[:, 2]
        return found.dist.copy(), rows

    def prepare_rows(self) -> None:
        """Load the compiled rows now (numba reads them from its cache: about 0.2 s in a
        process's first query) rather than at the first :meth:`rows` call: a mapping's
        first frame, a live loop's first tick, or each worker of a split recording."""
        self._compiled_state()

    def _compiled_rows(self) -> tuple[FloatArray, FloatArray] | None:
        """:meth:`rows` (closest contact per pair, detected now) with the contacts read and
        the rows computed by compiled code (:mod:`retarget.model._contact_kernel`, the same
        rows bit for bit); None when compiled code cannot run here (numba not installed) or
        found more pairs than its buffers hold (the Python code then runs)."""
        state = self._compiled_state()
        if state is None:
            return None
        model, data = self.model, self.data
        mujoco.mj_collision(model, data)
        if not data.ncon:
            return np.zeros(0), np.zeros((0, model.nv))
        dist = data.contact.dist
        offsets = _contact_offsets(data)
        kernel, arguments, out_dist, out_rows = state
        k = kernel(int(model._address), int(data._address), dist, *offsets, *arguments)
        if k < 0:
            return None
        return out_dist[:k].copy(), out_rows[:k].copy()

    def _compiled_state(self) -> _CompiledRows | None:
        """The compiled rows function and its buffers (made on first use), or None."""
        if not self._compiled_tried:
            self._compiled_tried = True
            kernel = native.compiled("retarget.model._contact_kernel", "contact_rows")
            if kernel is not None:
                buffers = self._compiled_buffers(kernel)
                model, data = self.model, self.data
                # numba loads (or compiles) the function now for the views the binding gives:
                # strided (several contacts) and contiguous (one); +inf: none is read further
                views = (np.full((2, 2), np.inf)[:, 0], np.full(1, np.inf))
                try:
                    for view in views:
                        kernel(int(model._address), int(data._address), view, 0, 0, 0, *buffers[1])
                except Exception:  # numba cannot compile it here: the Python code runs
                    return None
                self._compiled = buffers
        return self._compiled

    def _compiled_buffers(self, kernel: Callable[..., int]) -> _CompiledRows:
        """The arguments of the compiled rows function after the contacts and offsets."""
        model = self.model
        nv, capacity = model.nv, _COMPILED_PAIRS
        allowed = self._allowed_rows
        filtered = allowed is not None
        allowed_array = np.asarray(allowed if filtered else [[True]], dtype=np.bool_)
        out_dist, out_rows = np.zeros(capacity), np.zeros((capacity, nv))
        arguments = (
            self._limit, allowed_array, filtered,
            np.asarray(model.geom_bodyid, dtype=np.int32), np.zeros((2, 3, nv)),
            np.zeros((2, 3)), np.zeros((capacity, 2), dtype=np.int32),
            np.zeros(capacity, dtype=np.int64), out_dist, out_rows,
        )  # fmt: skip
        return kernel, arguments, out_dist, out_rows


class HandContacts(ContactQuery):
    """Contact queries on one hand (its own ``MjData``; not shared between threads).

    ``margin`` [m]: contacts are reported for surfaces closer than it (0: overlaps and
    touches only; the avoidance constraints use a detection distance). Configurations are the
    hand's actuated ``q`` (n,) or a full MuJoCo ``qpos`` (:meth:`update_qpos`).
    """

    def __init__(self, hand: Hand, margin: float = 0.0) -> None:
        if not (math.isfinite(margin) and margin >= 0):
            raise InputError(f"contact margin must be a finite distance >= 0 [m], got {margin!r}")
        self.hand = hand
        self.twin = mujoco_twin(hand)
        self.geometry = contact_geometry(hand)
        model = _contact_model(hand, float(margin))
        # the compiled contact model excludes the skipped pairs itself; the fallback copy of
        # the twin's model needs the filter
        filtered = not model.nexclude and bool(self.geometry.skipped_links)
        super().__init__(model, float(margin), self.geometry.allowed if filtered else None)
        self._allowed = self.geometry.allowed
        thumb = self.geometry.thumb
        self._pinch: list[tuple[str, list[tuple[int, int]]]] = []
        if thumb is not None:
            for key in self.geometry.pinch_keys:
                pairs = [
                    (int(a), int(b))
                    for a in self.geometry.tip_geoms[thumb]
                    for b in self.geometry.tip_geoms[key]
                ]
                self._pinch.append((key, pairs))

    @property
    def has_geometry(self) -> bool:
        """False for a hand without collision geometry (nothing to measure)."""
        return self.geometry.has_geometry

    # ----------------------------------------------------------------- state
    def update(self, q: ArrayLike, jacobians: bool = False) -> None:
        """Forward kinematics at actuated ``q`` (n,) (mimic joints filled in)."""
        self.twin.qpos(q, out=self.data.qpos)
        self._kinematics(jacobians)

    # ----------------------------------------------------------------- measures
    def penetration(self) -> tuple[float, tuple[int, int] | None]:
        """(deepest overlap [m], 0 when none; its geom pair or None) at the current
        configuration."""
        found = self.contacts()
        if not len(found) or float(found.dist.min()) >= 0.0:
            return 0.0, None
        i = int(np.argmin(found.dist))
        return -float(found.dist[i]), (int(found.geoms[i, 0]), int(found.geoms[i, 1]))

    def pinch_gaps(self) -> dict[str, float]:
        """Surface distance [m] from the thumb's distal link to each opposing fingertip's
        distal link at the current configuration (empty without a thumb with geometry)."""
        out = {}
        for key, pairs in self._pinch:
            out[key] = min(
                mujoco.mj_geomDistance(self.model, self.data, a, b, PINCH_DISTMAX_M, self._fromto)
                for a, b in pairs
            )
        return out

    def pinch_gap(self, key: str) -> tuple[float, FloatArray, FloatArray]:
        """(surface distance [m] thumb -> fingertip ``key``, its distance Jacobian (nv,) w.r.t.
        ``qpos``, the closest point pair (6,) from the thumb to the finger) at the current
        configuration (updated with ``jacobians=True``)."""
        pairs = dict(self._pinch).get(key)
        if pairs is None:
            raise InputError(
                f"hand {self.hand.name!r}: no pinch between the thumb and {key!r}; pinch "
                f"fingertips: {', '.join(self.geometry.pinch_keys) or '(none)'}"
            )
        best, best_pair, fromto = math.inf, pairs[0], np.zeros(6)
        for a, b in pairs:
            d = mujoco.mj_geomDistance(self.model, self.data, a, b, PINCH_DISTMAX_M, self._fromto)
            if d < best:
                best, best_pair = d, (a, b)
                fromto[:] = self._fromto
        normal = fromto[3:] - fromto[:3]
        norm = float(np.linalg.norm(normal))
        if norm < 1e-12:
            return best, np.zeros(self.model.nv), fromto
        normal /= norm
        if best < 0:
            normal = -normal  # fromto runs against the separating direction when overlapping
        row = self.distance_row(best_pair, fromto[:3], fromto[3:], normal)
        return best, row, fromto

    def contact_links(self, depth: float = 0.0) -> set[str]:
        """Names of the links (URDF links; bodies welded to them too) of every measured pair
        overlapping by more than ``depth`` [m] at the current configuration."""
        found = self.contacts()
        names: set[str] = set()
        model = self.model
        for (g1, g2), d in zip(found.geoms, found.dist):
            if d < -depth:
                names.add(model.body(int(self._bodies[g1])).name)
                names.add(model.body(int(self._bodies[g2])).name)
        return names

    def link_pair(self, geoms: tuple[int, int]) -> str:
        """``link_a|link_b`` of a geom pair."""
        names = self.geometry.link_names
        a, b = (int(self.geometry.link_of_geom[g]) for g in geoms)
        return f"{names[a]}|{names[b]}"


# --------------------------------------------------------------------------- reports
def tip_pinch_distances(hand: Hand, q: ArrayLike) -> tuple[FloatArray, list[str]]:
    """The master's pinch distance: per frame, the distance [mm] between its thumb's fingertip
    frame and the nearest other fingertip frame (T,), and that fingertip's key per frame.
    Fingertip frames, not surfaces: a master (the human model) has no collision geometry.
    A hand without a thumb or another fingertip gives NaN."""
    arr = np.atleast_2d(hand.check_frames(q))
    keys = list(hand.fingertip_frames)
    if "thumb" not in keys or len(keys) < 2:
        return np.full(arr.shape[0], np.nan), [""] * arr.shape[0]
    others = [k for k in keys if k != "thumb"]
    tips = HandKinematics(hand).tip_positions(arr, ["thumb", *others])
    distances = np.linalg.norm(tips[:, 1:] - tips[:, :1], axis=2) * 1e3
    nearest = np.argmin(distances, axis=1)
    return distances[np.arange(arr.shape[0]), nearest], [others[i] for i in nearest]


@dataclass
class ContactReport:
    """Contact measures of a slave recording (see the module docstring).

    ``frames``; ``has_geometry`` (False: every measure is None and :attr:`status` says "no
    collision geometry"); ``tolerance_mm``; per frame: ``depth_mm`` (T,) the deepest
    penetration [mm] (0: none), ``pair`` the link pair of it (``link|link`` or ""),
    ``pinch_gap_mm`` (T,) the thumb's distance to the nearest opposing fingertip [mm] (None
    when the hand cannot oppose), ``pinch_finger`` that fingertip's key.
    """

    hand: str
    frames: int
    has_geometry: bool
    tolerance_mm: float = DEFAULT_TOLERANCE_MM
    depth_mm: FloatArray | None = None
    pair: list[str] = field(default_factory=list)
    pinch_gap_mm: FloatArray | None = None
    pinch_finger: list[str] = field(default_factory=list)
    skipped: tuple[tuple[str, str, str], ...] = ()

    @property
    def status(self) -> str:
        """ "ok" or "no collision geometry"."""
        return "ok" if self.has_geometry else NO_GEOMETRY

    @property
    def deepest_mm(self) -> float | None:
        """The deepest penetration over the recording [mm] (None without geometry)."""
        if self.depth_mm is None:
            return None
        return float(self.depth_mm.max()) if self.depth_mm.size else 0.0

    @property
    def frames_over(self) -> int | None:
        """Frames deeper than the tolerance."""
        if self.depth_mm is None:
            return None
        return int(np.count_nonzero(self.depth_mm > self.tolerance_mm))

    @property
    def fraction_over(self) -> float | None:
        """The share of frames deeper than the tolerance (None without geometry)."""
        over = self.frames_over
        if over is None:
            return None
        return over / self.frames if self.frames else 0.0

    def pinch_on(self, master_mm: ArrayLike, below_mm: float) -> tuple[int, float | None]:
        """(frames where the master's pinch distance ``master_mm`` (T,) is at most
        ``below_mm``, the largest slave pinch gap [mm] on them, or None)."""
        master = np.asarray(master_mm, dtype=float)
        if self.pinch_gap_mm is None or master.shape != self.pinch_gap_mm.shape:
            return 0, None
        on = master <= below_mm
        count = int(np.count_nonzero(on))
        return count, (float(self.pinch_gap_mm[on].max()) if count else None)

    def summary(self) -> str:
        """One line for a terminal."""
        if not self.has_geometry:
            return f"contacts ({self.hand}): {NO_GEOMETRY}"
        deepest, fraction = self.deepest_mm or 0.0, self.fraction_over or 0.0
        text = (
            f"contacts ({self.hand}): deepest self-penetration {deepest:.2f} mm, "
            f"{fraction:.1%} of {self.frames} frames deeper than {self.tolerance_mm:g} mm"
        )
        if self.depth_mm is not None and self.depth_mm.size and deepest > 0:
            text += f" (deepest: {self.pair[int(np.argmax(self.depth_mm))]})"
        if self.pinch_gap_mm is not None and self.pinch_gap_mm.size:
            text += f"; pinch gap min {float(self.pinch_gap_mm.min()):.2f} mm"
        return text

    def write_csv(
        self, path: str | Path, time: ArrayLike | None = None, force: bool = False
    ) -> Path:
        """Per-frame CSV (atomically; ``force`` as :func:`~retarget.io.files.atomic_path`):
        ``frame``, [``time``], ``penetration_mm``, ``pair``, ``pinch_gap_mm``,
        ``pinch_finger``; empty cells where a measure does not exist."""
        out = Path(path)
        times = None if time is None else np.asarray(time, dtype=float)
        with (
            atomic_path(out, force=force) as tmp,
            open(tmp, "w", newline="", encoding="utf-8") as handle,
        ):
            writer = csv.writer(handle)
            header = ["frame", *(["time"] if times is not None else [])]
            writer.writerow([*header, "penetration_mm", "pair", "pinch_gap_mm", "pinch_finger"])
            for t in range(self.frames):
                row: list[object] = [t]
                if times is not None:
                    row.append(f"{times[t]:.6f}")
                row.append("" if self.depth_mm is None else f"{self.depth_mm[t]:.4f}")
                row.append(self.pair[t] if self.pair else "")
                row.append("" if self.pinch_gap_mm is None else f"{self.pinch_gap_mm[t]:.4f}")
                row.append(self.pinch_finger[t] if self.pinch_finger else "")
                writer.writerow(row)
        return out


def contact_report(
    hand: Hand,
    q: ArrayLike,
    tolerance_mm: float = DEFAULT_TOLERANCE_MM,
    contacts: HandContacts | None = None,
) -> ContactReport:
    """Measure every frame of ``q`` (n,) or (T, n) on ``hand`` (see the module docstring)."""
    if not (isinstance(tolerance_mm, (int, float)) and math.isfinite(tolerance_mm)):
        raise InputError(f"contact tolerance must be a finite number [mm], got {tolerance_mm!r}")
    arr = np.atleast_2d(hand.check_frames(q))
    frames = arr.shape[0]
    probe = contacts if contacts is not None else HandContacts(hand)
    if not probe.has_geometry:
        return ContactReport(hand=hand.name, frames=frames, has_geometry=False)
    depth = np.zeros(frames)
    pairs = [""] * frames
    opposes = probe.geometry.can_oppose
    gaps = np.zeros(frames) if opposes else None
    fingers = [""] * frames if opposes else []
    for t in range(frames):
        probe.update(arr[t])
        d, pair = probe.penetration()
        depth[t] = d * 1e3
        if pair is not None:
            pairs[t] = probe.link_pair(pair)
        if gaps is not None:
            found = probe.pinch_gaps()
            key = min(found, key=found.__getitem__)
            gaps[t], fingers[t] = found[key] * 1e3, key
    return ContactReport(
        hand=hand.name,
        frames=frames,
        has_geometry=True,
        tolerance_mm=float(tolerance_mm),
        depth_mm=depth,
        pair=pairs,
        pinch_gap_mm=gaps,
        pinch_finger=fingers,
        skipped=probe.geometry.skipped,
    )


def describe_skipped(geometry: ContactGeometry) -> Sequence[str]:
    """``link_a - link_b: reason`` for each skipped link pair."""
    return [f"{a} - {b}: {why}" for a, b, why in geometry.skipped]
