"""Our mappings side by side with dex-retargeting 0.5.0 and dexi-rs 0.4.1 on the Allegro hand.

Every method gets the same input sequence and is measured on the same kinematic model:

* input: fingertip vectors wrist -> thumb, index, middle, ring tip in the hand frame (see
  :mod:`retarget.bench.inputs`), from the MediaPipe keypoints or from the demo recording's
  human fingertips (the human model's forward kinematics);
* the peers run their own vector-retargeting config for the Allegro right hand (the
  ``teleop/allegro_hand_right.yml`` shipped in dex-retargeting's wheel: scaling 1.6, SLSQP,
  huber loss), with two overrides so that all methods drive one model: ``urdf_path`` is our
  processed Allegro URDF (example-robot-data's, geometry stripped) and the origin link is our
  palm frame ``palm`` (95 mm below ``palm_link``: the same place as their ``wrist`` link), and
  ``low_pass_alpha`` 1 (their output filter off, so each method is measured on its solution);
* error: per frame, the mean over the four fingers of || (tip - palm)(q) - 1.6 v || [mm], with
  ``v`` the input vector, computed by our Pinocchio model of the Allegro hand for every method.

A peer that cannot be imported or built gives a row saying why instead of numbers.
"""

from __future__ import annotations

import importlib.metadata
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from retarget.bench.fingertip_adapter import fingertip_solver
from retarget.bench.inputs import FINGERS, hand_fingertip_vectors
from retarget.bench.report import short_error
from retarget.bench.timing import stats_from_ns
from retarget.mappings.factory import mapping
from retarget.model.registry import load_hand

if TYPE_CHECKING:
    from retarget.model.hand import Hand

FloatArray = NDArray[np.float64]

SLAVE = "allegro"
#: Their vector config for the Allegro right hand, as shipped in dex-retargeting 0.5.0
#: (``configs/teleop/allegro_hand_right.yml``); used when only dexi-rs is installed.
ALLEGRO_VECTOR_CONFIG: dict[str, Any] = {
    "type": "vector",
    "urdf_path": "allegro_hand/allegro_hand_right.urdf",
    "target_origin_link_names": ["wrist", "wrist", "wrist", "wrist"],
    "target_task_link_names": ["link_15.0_tip", "link_3.0_tip", "link_7.0_tip", "link_11.0_tip"],
    "scaling_factor": 1.6,
    "target_link_human_indices": [[0, 0, 0, 0], [4, 8, 12, 16]],
    "low_pass_alpha": 0.2,
}
#: MediaPipe keypoint index -> fingertip key (0 is the wrist).
KEYPOINT_KEYS: dict[int, str] = {4: "thumb", 8: "index", 12: "middle", 16: "ring", 20: "pinkie"}
#: The peers' distribution names (their versions are read from the installed metadata).
PEERS: tuple[str, ...] = ("dex-retargeting", "dexi-rs")


def peer_version(distribution: str) -> str | None:
    """The installed version of ``distribution`` (importlib.metadata), None if not installed."""
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return None


def peer_label(distribution: str) -> str:
    """The peer's row label: name, installed version, ``(vector)`` (the config type used)."""
    found = peer_version(distribution)
    return f"{distribution} {found} (vector)" if found else f"{distribution} (vector)"


@contextmanager
def temporary_files_in(folder: str | Path) -> Iterator[None]:
    """Point :mod:`tempfile`'s default folder at ``folder`` for the duration (restored after):
    dex-retargeting's ``RetargetingConfig.build()`` makes a ``dex_retargeting-*`` folder with
    :func:`tempfile.mkdtemp` on every call and never removes it; inside this context those
    folders land in ``folder`` (a bench temporary folder that is removed afterwards)."""
    previous = tempfile.tempdir
    tempfile.tempdir = str(folder)
    try:
        yield
    finally:
        tempfile.tempdir = previous


@dataclass
class PeerRow:
    """One method on one input: time per frame [us] and fingertip-vector error [mm]."""

    input: str
    method: str
    frames: int = 0
    median_us: float | None = None
    p99_us: float | None = None
    error_mean_mm: float | None = None
    error_p95_mm: float | None = None
    status: str = "ok"
    note: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (floats rounded)."""
        out: dict[str, Any] = {"input": self.input, "method": self.method, "frames": self.frames}
        for key in ("median_us", "p99_us", "error_mean_mm", "error_p95_mm"):
            value = getattr(self, key)
            out[key] = None if value is None else round(float(value), 3)
        out.update(status=self.status, note=self.note, **self.extra)
        return out


# --------------------------------------------------------------------------- configs
def stripped_urdf(hand: Hand, folder: Path) -> Path:
    """Write ``hand``'s processed URDF without visual and collision geometry; returns the path."""
    robot = ET.fromstring(hand.source.xml)
    for link in robot.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    path = folder / f"{hand.name}.urdf"
    path.write_text(ET.tostring(robot, encoding="unicode"), encoding="utf-8")
    return path


def vector_config(hand: Hand, urdf: Path) -> tuple[dict[str, Any], str]:
    """Their Allegro vector config with our overrides, and where it came from."""
    source = "built-in copy of dex-retargeting's teleop/allegro_hand_right.yml"
    config = {k: (list(v) if isinstance(v, list) else v) for k, v in ALLEGRO_VECTOR_CONFIG.items()}
    try:  # deferred: the peers are the optional 'bench' extra
        import dex_retargeting
        import yaml

        path = Path(dex_retargeting.__file__).parent / "configs/teleop/allegro_hand_right.yml"
        with path.open(encoding="utf-8") as handle:
            config = dict(yaml.safe_load(handle)["retargeting"])
        source = f"dex_retargeting/configs/teleop/{path.name}"
    except Exception:  # no dex-retargeting: the built-in copy is used
        pass
    config["urdf_path"] = str(urdf)
    config["target_origin_link_names"] = [hand.palm_frame] * len(config["target_origin_link_names"])
    config["low_pass_alpha"] = 1.0
    return config, source


# --------------------------------------------------------------------------- inputs
def keypoint_array(vectors: FloatArray, keys: Sequence[str]) -> FloatArray:
    """Fingertip vectors (T, k, 3) as 21 MediaPipe-ordered keypoints (T, 21, 3): wrist at 0,
    the tips of ``keys`` at their MediaPipe indices, NaN elsewhere."""
    out = np.full((vectors.shape[0], 21, 3), np.nan)
    out[:, 0] = 0.0
    index = {v: k for k, v in KEYPOINT_KEYS.items()}
    for j, key in enumerate(keys):
        out[:, index[key]] = vectors[:, j]
    return out


def reference_vectors(config: dict[str, Any], keypoints: FloatArray) -> FloatArray:
    """The vector config's input per frame (T, k, 3): task minus origin keypoints."""
    indices = np.asarray(config["target_link_human_indices"], dtype=int)
    return keypoints[:, indices[1]] - keypoints[:, indices[0]]


def fingertip_error_mm(hand: Hand, q: FloatArray, targets: FloatArray) -> FloatArray:
    """Per frame mean over fingers of ||(tip - palm)(q) - target|| [mm], (T,)."""
    achieved = hand_fingertip_vectors(hand, q, FINGERS)
    return np.linalg.norm(achieved - targets, axis=2).mean(axis=1) * 1e3


# --------------------------------------------------------------------------- runners
Solver = Callable[[int], FloatArray]


def _measure(
    solve: Solver, frames: int, repeats: int, reset: Callable[[], None]
) -> tuple[FloatArray, FloatArray]:
    """Run ``solve(t)`` over all frames ``repeats`` times (reset before each pass); returns
    (outputs of the first pass (T, n), per-call times [ns] of all passes)."""
    outputs = []
    times = []
    clock = time.perf_counter_ns
    for r in range(repeats):
        reset()
        for t in range(frames):
            start = clock()
            q = solve(t)
            times.append(clock() - start)
            if r == 0:
                outputs.append(np.array(q, dtype=float))
    return np.array(outputs), np.array(times)


def _order(names: Sequence[str], hand: Hand) -> NDArray[np.int_]:
    """Indices picking ``hand``'s joints out of a vector ordered by ``names``."""
    return np.array([list(names).index(j) for j in hand.joint_names], dtype=int)


def _row(
    label: str,
    method: str,
    hand: Hand,
    solve: Solver,
    reset: Callable[[], None],
    targets: FloatArray,
    repeats: int,
    note: str = "",
) -> PeerRow:
    q, ns = _measure(solve, len(targets), repeats, reset)
    stats = stats_from_ns(ns)
    err = fingertip_error_mm(hand, q, targets)
    return PeerRow(
        input=label,
        method=method,
        frames=len(targets),
        median_us=stats.median_us,
        p99_us=stats.p99_us,
        error_mean_mm=float(err.mean()),
        error_p95_mm=float(np.percentile(err, 95)),
        note=note,
    )


@dataclass(frozen=True)
class PeerRun:
    """One peer measurement: the input's ``label``, the robot ``hand``, the peer's vector
    ``config``, the reference vectors ``ref`` (T, k, 3) [m] it takes, the ``targets`` its error
    is scored on (T, k, 3) [m] and how many ``repeats`` of the sequence are timed."""

    label: str
    hand: Hand
    config: dict[str, Any]
    ref: FloatArray
    targets: FloatArray
    repeats: int

    def fields(self) -> tuple[str, Hand, dict[str, Any], FloatArray, FloatArray, int]:
        """The fields in declaration order."""
        return self.label, self.hand, self.config, self.ref, self.targets, self.repeats


def _failure(label: str, method: str, exc: BaseException, what: str) -> PeerRow:
    text = short_error(exc)
    return PeerRow(input=label, method=method, status=f"{what}: {text}")


def dex_retargeting_row(run: PeerRun) -> PeerRow:
    """dex-retargeting's SeqRetargeting on the vector config."""
    label, hand, config, ref, targets, repeats = run.fields()
    method = peer_label("dex-retargeting")
    try:  # deferred: the peers are the optional 'bench' extra
        from dex_retargeting.retargeting_config import RetargetingConfig
    except Exception as exc:  # any import failure is reported in the row
        return _failure(label, method, exc, "not installed")
    try:
        with (
            tempfile.TemporaryDirectory(prefix="retarget-bench-dex-") as scratch,
            temporary_files_in(scratch),
        ):
            retargeting = RetargetingConfig.from_dict(dict(config)).build()
        order = _order(retargeting.joint_names, hand)
    except Exception as exc:
        return _failure(label, method, exc, "cannot build")
    frames = ref.astype(np.float32)

    def solve(t: int) -> FloatArray:
        return np.asarray(retargeting.retarget(frames[t]))[order]

    return _row(label, method, hand, solve, retargeting.reset, targets, repeats)


def dexi_rs_row(run: PeerRun) -> PeerRow:
    """dexi-rs's SeqRetargeting (Rust) on the same config."""
    label, hand, config, ref, targets, repeats = run.fields()
    method = peer_label("dexi-rs")
    try:  # deferred: the peers are the optional 'bench' extra
        import dexi_rs
    except Exception as exc:
        return _failure(label, method, exc, "not installed")
    try:
        fields = dict(config)
        fields["target_link_human_indices"] = [
            list(map(int, r)) for r in fields["target_link_human_indices"]
        ]
        retargeting = dexi_rs.load_config(fields).build()
        order = _order(retargeting.joint_names, hand)
    except Exception as exc:
        return _failure(label, method, exc, "cannot build")
    flat = [row.reshape(-1).tolist() for row in ref]

    def solve(t: int) -> FloatArray:
        return np.asarray(retargeting.retarget(flat[t]))[order]

    return _row(label, method, hand, solve, retargeting.reset, targets, repeats)


def subspace_row(
    label: str, hand: Hand, q_human: FloatArray | None, targets: FloatArray, repeats: int
) -> PeerRow:
    """Our subspace mapping human -> Allegro, from human joint angles (T, 23) or from tracked
    keypoints (T, 21, 3), to which the human model is fitted first (``m.map_keypoints``, one
    frame at a time, warm-started)."""
    method = "retarget subspace"
    if q_human is None:
        return PeerRow(
            input=label,
            method=method,
            status="n/a: the input has neither joint angles nor keypoints",
        )

    m = mapping("human", hand)
    frames = [np.array(q) for q in q_human]
    note = "not a fingertip objective: its error is shown for reference"
    if q_human.ndim == 3:
        return _row(
            label,
            method,
            hand,
            lambda t: m.map_keypoints(frames[t]).q,
            m.reset,
            targets,
            repeats,
            note=f"{note}; the human model fitted to the keypoints first (keypoint_fit)",
        )
    return _row(
        label,
        method,
        hand,
        lambda t: m(frames[t]),
        m.reset,
        targets,
        repeats,
        note=note,
    )


def fingertip_row(
    label: str,
    hand: Hand,
    q_human: FloatArray | None,
    vectors: FloatArray,
    targets: FloatArray,
    scale: float,
    repeats: int,
) -> PeerRow:
    """Our fingertip mapping (mink) on the same fingertip targets, when it exists."""
    method = "retarget fingertip (mink)"
    try:
        solver = fingertip_solver(hand, q_human, vectors, scale)
    except Exception as exc:  # missing module or API: the row says so
        return _failure(label, method, exc, "not available")
    return _row(label, method, hand, solver.solve, solver.reset, targets, repeats, note=solver.note)


def peer_rows(
    inputs: Sequence[tuple[str, FloatArray, FloatArray | None]],
    repeats: int,
    skip_peers: bool = False,
) -> tuple[list[PeerRow], dict[str, Any]]:
    """All rows for every input (label, fingertip vectors (T, 4, 3) [m] for FINGERS in the
    hand frame, the human input: joint angles (T, 23), keypoints (T, 21, 3) [m] or None), and
    the config used."""
    hand = load_hand(SLAVE)
    rows: list[PeerRow] = []
    with tempfile.TemporaryDirectory(prefix="retarget-bench-") as tmp:
        urdf = stripped_urdf(hand, Path(tmp))
        config, source = vector_config(hand, urdf)
        scale = float(config["scaling_factor"])
        for label, vectors, q_human in inputs:
            keypoints = keypoint_array(vectors, FINGERS)
            ref = reference_vectors(config, keypoints)
            targets = ref * scale
            if skip_peers:
                for name in PEERS:
                    rows.append(
                        PeerRow(
                            input=label, method=peer_label(name), status="skipped (--skip-peers)"
                        )
                    )
            else:
                run = PeerRun(label, hand, config, ref, targets, repeats)
                rows.append(dex_retargeting_row(run))
                rows.append(dexi_rs_row(run))
            rows.append(fingertip_row(label, hand, q_human, vectors, targets, scale, repeats))
            rows.append(subspace_row(label, hand, q_human, targets, repeats))
    add_ratios(rows)
    shown = {k: v for k, v in config.items() if k != "urdf_path"}
    shown["urdf_path"] = f"<processed {SLAVE} URDF, geometry stripped>"
    return rows, {"config_source": source, "config": shown}


def add_ratios(rows: list[PeerRow]) -> None:
    """Per input, time and error of each row relative to dexi-rs's (x times dexi-rs)."""
    for label in {r.input for r in rows}:
        base = next(
            (
                r
                for r in rows
                if r.input == label and r.method.startswith("dexi-rs") and r.status == "ok"
            ),
            None,
        )
        for r in rows:
            if r.input != label or r.status != "ok" or base is None:
                continue
            assert base.median_us and base.error_mean_mm is not None
            r.extra["time_vs_dexi_rs"] = round(float(r.median_us or 0) / base.median_us, 3)
            if base.error_mean_mm > 0 and r.error_mean_mm is not None:
                r.extra["error_vs_dexi_rs"] = round(r.error_mean_mm / base.error_mean_mm, 3)
