"""Contacts in the mappings: the measures in the bench rows and in ``retarget map``, the
collision-avoidance post-step (retarget/mappings/avoidance.py), the fingertip IK's
self-collision limit and the pinch terms."""

from __future__ import annotations

import csv
from pathlib import Path

import mink
import numpy as np
import pytest

import retarget
from retarget.bench.quality import QualityInput, quality_row
from retarget.cli.main import main
from retarget.errors import DescriptorError, MappingError
from retarget.io.bundled import demo_recording_path
from retarget.io.recording import read_recording
from retarget.mappings.avoidance import (
    DEFAULT_PINCH_MM,
    PINCH_RELEASE,
    ContactPostStep,
    pinch_threshold_mm,
    pinch_weight,
)
from retarget.mappings.options import GeometricOptions, JointOptions, SubspaceOptions
from retarget.model.contact import ContactReport, contact_report, tip_pinch_distances
from retarget.model.descriptor import descriptor_to_toml
from retarget.model.kinematics import HandKinematics
from retarget.model.registry import clear_cache
from retarget.model.resources import robots_dir
from retarget.viewer import PairViewer


def _demo_q(stride: int = 1) -> np.ndarray:
    return read_recording(demo_recording_path()).for_hand(retarget.load_hand("human"))[::stride]


#: the Allegro these figures were measured on: its thumb origin before 8633513 (0.6; now 1.0)
OLD_ALLEGRO = "allegro_06"


def _old_allegro(folder: Path) -> Path:
    """A registry holding :data:`OLD_ALLEGRO`, the shipped Allegro with joint_12.0 = 0.6 at
    the origin. The post-step tests below pin figures (penetration, frames moved, the jump
    bound) measured on that descriptor; they test the post-step, not the descriptor."""
    text = (robots_dir() / "allegro.toml").read_text()
    assert '"joint_12.0" = 1.0' in text
    text = text.replace('"joint_12.0" = 1.0', '"joint_12.0" = 0.6')
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{OLD_ALLEGRO}.toml").write_text(
        text.replace('name = "allegro"', f'name = "{OLD_ALLEGRO}"'), encoding="utf-8"
    )
    return folder


# --------------------------------------------------------------------------- measures
def test_quality_rows_carry_the_contact_columns(tmp_path: Path) -> None:
    data = QualityInput(label="demo", master="human", q=_demo_q())
    row = quality_row(data, OLD_ALLEGRO, "subspace", _old_allegro(tmp_path))
    assert row.contact == "ok"
    assert row.penetration_mm == pytest.approx(14.7, abs=0.3)
    assert row.penetration_fraction == pytest.approx(0.22, abs=0.01)
    assert row.pinch_frames == 0 and row.pinch_gap_mm is None  # the demo never pinches < 10 mm
    out = row.as_dict()
    assert {"penetration_mm", "penetration_fraction", "pinch_frames", "pinch_gap_mm"} <= set(out)
    bare = quality_row(data, "sdh8", "subspace")
    assert bare.contact == "no collision geometry" and bare.penetration_mm is None


def test_map_prints_the_contact_summary_and_writes_the_csv(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, contacts = tmp_path / "out.csv", tmp_path / "contacts.csv"
    registry = str(_old_allegro(tmp_path / "reg"))
    args = ["map", "--from", "human", "--to", OLD_ALLEGRO, "--registry", registry, "--input",
            str(demo_recording_path())]  # fmt: skip
    assert main([*args, "--output", str(out), "--contacts", str(contacts)]) == 0
    printed = capsys.readouterr().out
    assert (
        f"contacts ({OLD_ALLEGRO}): deepest self-penetration 14.68 mm, 21.6% of 679 frames"
        in printed
    )
    rows = list(csv.reader(contacts.open()))
    assert rows[0][:3] == ["frame", "time", "penetration_mm"] and len(rows) == 680
    assert max(float(r[2]) for r in rows[1:]) == pytest.approx(14.68, abs=0.01)
    assert main([*args, "--output", str(out), "--contacts", str(tmp_path / "c.txt")]) == 2
    assert "the per-frame contacts file is CSV (FILE.csv)" in capsys.readouterr().err
    assert main([*args, "--output", str(out), "--no-contacts"]) == 0
    assert "contacts (" not in capsys.readouterr().out


# --------------------------------------------------------------------------- post-step
def _report(slave: str, q: np.ndarray) -> ContactReport:
    return contact_report(retarget.load_hand(slave), q)


@pytest.mark.parametrize("method", ["subspace", "joint", "geometric"])
def test_post_step_leaves_no_frame_deeper_than_a_millimetre(method: str, tmp_path: Path) -> None:
    """On the shipped Allegro and on the one at its old thumb origin. On the shipped one the
    thumb sweeps over the index into the palm: without the release limit
    (``RELEASE_FRACTION``) the subspace's post-step let the index go back in one frame,
    a jump of 0.17 rad, 1.8x the mapping's own largest."""
    q = _demo_q()
    reg = _old_allegro(tmp_path)
    for slave in ("allegro", OLD_ALLEGRO):
        _no_deep_frame_and_no_jump(q, slave, method, reg)


def _no_deep_frame_and_no_jump(q: np.ndarray, slave: str, method: str, reg: Path) -> None:
    plain = retarget.mapping("human", slave, method, registry=reg)
    avoided = retarget.mapping(
        "human", slave, method, avoid_collisions=True, pinch=False, registry=reg
    )
    before, after = plain.map(q), avoided.map(q)
    report = contact_report(avoided.slave, after.q)
    assert report.frames_over == 0 and (report.deepest_mm or 0.0) < 0.5
    assert after.clamped == before.clamped  # counted before the post-step, as without it
    assert np.all(after.q >= avoided.slave.lower) and np.all(after.q <= avoided.slave.upper)
    # continuous: no joint jumps much more between frames than the mapping's own output does
    jump = np.abs(np.diff(after.q, axis=0)).max()
    assert jump <= 1.5 * np.abs(np.diff(before.q, axis=0)).max() + 1e-9


def test_post_step_changes_only_colliding_frames_and_moves_them_little() -> None:
    q = _demo_q()
    plain = retarget.mapping("human", "allegro")(q)
    m = retarget.mapping("human", "allegro", avoid_collisions=True, pinch=False)
    out = m(q)
    depth = _report("allegro", plain).depth_mm
    assert depth is not None
    clear = depth == 0.0
    changed = np.any(out != plain, axis=1)
    assert changed[depth > 1.0].all()
    # a clear frame is left alone unless it is the end of a contact the stream came out of
    assert np.count_nonzero(changed & clear) <= 0.05 * len(q)
    t = int(np.argmax(depth))
    origin = retarget.load_hand("allegro").origin  # a clear pose: the post-step's is nearer
    assert np.linalg.norm(out[t] - plain[t]) < np.linalg.norm(origin - plain[t])


def test_post_step_is_warm_started_frame_by_frame_and_reset() -> None:
    q = _demo_q(3)
    m = retarget.mapping("human", "allegro", "joint", avoid_collisions=True)
    batch = m(q)
    m.reset()
    one_by_one = np.array([m(frame) for frame in q])
    np.testing.assert_allclose(one_by_one, batch, atol=1e-12)
    assert isinstance(m.post, ContactPostStep) and m.post.moved > 0
    m.reset()
    assert m.post.moved == 0


def test_post_step_on_a_hand_without_collision_geometry_changes_nothing() -> None:
    q = _demo_q(5)
    np.testing.assert_array_equal(
        retarget.mapping("human", "sdh8", avoid_collisions=True)(q),
        retarget.mapping("human", "sdh8")(q),
    )


def test_contact_option_errors_name_the_option() -> None:
    with pytest.raises(
        MappingError, match=r"option 'avoid_collisions' must be True or False, got 1"
    ):
        retarget.mapping("human", "allegro", avoid_collisions=1)
    with pytest.raises(
        MappingError, match=r"option 'pinch' must be True, False or None, got 'yes'"
    ):
        retarget.mapping("human", "allegro", "geometric", pinch="yes")
    with pytest.raises(
        MappingError, match=r"option 'avoid_collisions' must be True, False or None"
    ):
        retarget.mapping("human", "allegro", "fingertip", avoid_collisions="on")
    assert SubspaceOptions().post_step == (False, False)
    assert SubspaceOptions(avoid_collisions=True).post_step == (True, True)
    assert JointOptions(avoid_collisions=True, pinch=False).post_step == (True, False)
    assert GeometricOptions(pinch=True).post_step == (False, True)


def test_pinch_weight_ramps_between_the_threshold_and_one_and_a_half_times_it() -> None:
    np.testing.assert_allclose(
        pinch_weight([0.0, 20.0, 25.0, 30.0, 40.0], 20.0), [1.0, 1.0, 0.5, 0.0, 0.0]
    )
    assert pinch_threshold_mm(retarget.load_hand("allegro")) == DEFAULT_PINCH_MM


def test_pinch_closes_the_tips_where_the_master_pinches() -> None:
    """The geometric method keeps the Allegro's thumb about 50 mm from the index when the
    demo's master pinches; with the pinch post-step the tips close to contact."""
    human = retarget.load_hand("human")
    q = _demo_q()
    master_mm, _ = tip_pinch_distances(human, q)
    plain = _report("allegro", retarget.mapping("human", "allegro", "geometric")(q))
    pinched = retarget.mapping("human", "allegro", "geometric", pinch=True)(q)
    report = _report("allegro", pinched)
    frames, before = plain.pinch_on(master_mm, DEFAULT_PINCH_MM)
    _, after = report.pinch_on(master_mm, DEFAULT_PINCH_MM)
    assert frames > 20 and before is not None and before > 30.0
    assert after is not None and after <= 5.0
    assert report.frames_over == 0  # closed to contact, not through it
    far = master_mm >= PINCH_RELEASE * DEFAULT_PINCH_MM + 15.0
    assert report.pinch_gap_mm is not None and plain.pinch_gap_mm is not None
    # where the master is well open, the pinch leaves the pose alone
    np.testing.assert_allclose(report.pinch_gap_mm[far][5:], plain.pinch_gap_mm[far][5:], atol=0.05)


# --------------------------------------------------------------------------- fingertip IK
def test_fingertip_ik_avoids_self_collision_by_default() -> None:
    q = _demo_q()
    on = retarget.mapping("human", "allegro", "fingertip")
    off = retarget.mapping("human", "allegro", "fingertip", avoid_collisions=False, pinch=False)
    assert on.ik.collision is not None and off.ik.collision is None and not off.pinches
    assert on.pinches
    report_on, report_off = _report("allegro", on(q)), _report("allegro", off(q))
    assert report_off.deepest_mm == pytest.approx(9.8, abs=0.3)
    assert report_on.frames_over == 0
    bare = retarget.mapping("human", "sdh8", "fingertip")
    assert bare.ik.collision is None and not bare.pinches


def test_fingertip_residual_is_to_the_unpinched_targets() -> None:
    q = _demo_q(4)
    m = retarget.mapping("human", "allegro", "fingertip")
    result = m.map(q)
    reached = HandKinematics(m.slave).tip_positions(result.q, m.tips)
    targets = m.targets(m.human_tips(q))
    assert result.residual is not None
    np.testing.assert_allclose(
        np.linalg.norm(reached - targets, axis=-1).max(axis=-1), result.residual, atol=1e-5
    )


def test_collision_rows_are_the_same_in_the_direct_qp_and_in_mink_solve_ik() -> None:
    """At poses of the demo stream where finger links are within the detection distance,
    the direct daqp step (collision rows appended to the box limit's) is the step
    mink.solve_ik takes with the same limit."""
    m = retarget.mapping("human", "allegro", "fingertip", pinch=False)
    poses = m(_demo_q(7))
    ik = m.ik
    assert ik.collision is not None
    ik.collision.reuse = 0.0
    rng = np.random.default_rng(15)
    checked = 0
    for pose in poses:
        ik.reset(pose)
        configuration = ik.configuration
        tips = configuration.data.xpos[ik.task.bodies]
        ik.task.set_targets(tips + rng.normal(scale=0.02, size=tips.shape))
        ik.regularization.set_reference(None)
        step = ik._direct.step(configuration.mink)
        if not ik.collision.distances.size:
            continue
        checked += 1
        assert step is not None
        expected = mink.solve_ik(
            configuration.mink,
            [ik.task, ik.regularization],
            1.0,
            "daqp",
            damping=ik.damping,
            limits=ik.limits,
        )
        np.testing.assert_allclose(step, expected, atol=1e-8)
        A, lower = ik.collision.rows(configuration.mink)
        assert np.all(A @ step >= lower - 1e-9)  # the limit holds in the step
    assert checked >= 10


# --------------------------------------------------------------------------- descriptor
def _allegro_copy(folder: Path, name: str, fingertip_extra: str) -> Path:
    text = (robots_dir() / "allegro.toml").read_text()
    text = text.replace('name = "allegro"', f'name = "{name}"')
    text = text.replace("scale = 1.25\n", f"scale = 1.25\n{fingertip_extra}\n")
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"{name}.toml").write_text(text, encoding="utf-8")
    clear_cache()
    return folder


def test_descriptor_pinch_threshold_sets_and_turns_off_the_pinch(tmp_path: Path) -> None:
    registry = _allegro_copy(tmp_path, "allegro_wide", "pinch_mm = 35.0")
    wide = retarget.load_hand("allegro_wide", registry=registry)
    assert wide.descriptor.fingertip is not None and wide.descriptor.fingertip.pinch_mm == 35.0
    assert pinch_threshold_mm(wide) == 35.0
    assert "pinch_mm = 35.0" in descriptor_to_toml(wide.descriptor)
    m = retarget.mapping("human", wide, "fingertip")
    assert m.pinches and m.pinch_mm == 35.0
    registry = _allegro_copy(tmp_path / "off", "allegro_nopinch", "pinch_mm = 0")
    off = retarget.load_hand("allegro_nopinch", registry=registry)
    assert not retarget.mapping("human", off, "fingertip").pinches
    post = retarget.mapping("human", off, "joint", avoid_collisions=True).post
    assert post is not None and post.avoid and not post.pinch


def test_descriptor_pinch_threshold_must_not_be_negative(tmp_path: Path) -> None:
    registry = _allegro_copy(tmp_path, "allegro_bad", "pinch_mm = -1")
    with pytest.raises(
        DescriptorError,
        match=r"hand 'allegro_bad': field 'fingertip.pinch_mm': must be >= 0 \[mm\] \(0: no pinch\), got -1",
    ):
        retarget.load_hand("allegro_bad", registry=registry)


def test_map_avoid_collisions_flags(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out.csv"
    registry = str(_old_allegro(tmp_path / "reg"))
    args = ["map", "--from", "human", "--to", OLD_ALLEGRO, "--registry", registry, "--input",
            str(demo_recording_path())]  # fmt: skip
    assert main([*args, "--output", str(out), "--avoid-collisions"]) == 0
    printed = capsys.readouterr().out
    assert "avoidance: 152 of 679 frames moved out of collision or pinched" in printed
    assert "deepest self-penetration 0.00 mm, 0.0% of 679 frames" in printed
    fingertip = [*args, "--output", str(out), "--method", "fingertip"]
    assert main([*fingertip, "--no-avoid-collisions", "--no-pinch"]) == 0
    assert "deepest self-penetration 9.79 mm, 45.2% of 679 frames" in capsys.readouterr().out


# --------------------------------------------------------------------------- viewer
class _Window:
    """A meshcat window that keeps the colour commands it is sent."""

    def __init__(self) -> None:
        self.colours: list[tuple[str, list[float]]] = []

    def send(self, command: object) -> None:
        data = command.lower()  # type: ignore[attr-defined]
        if data["type"] == "set_property" and data["property"] == "color":
            self.colours.append((data["path"], data["value"]))


def test_viewer_colours_the_links_in_contact() -> None:
    q = _demo_q()
    m = retarget.mapping("human", "allegro")
    qs = m(q)
    depth = _report("allegro", qs).depth_mm
    assert depth is not None
    deep, clear = int(np.argmax(depth)), int(np.argmin(depth))
    window = _Window()
    viewer = PairViewer(m.master, m.slave, window=window, show_contacts=True)
    assert viewer.in_contact == frozenset() and window.colours == []
    viewer.update(q[deep], qs[deep])
    assert {"palm_link", "link_15.0"} <= viewer.in_contact
    red = [c for _, c in window.colours]
    assert red and all(c[:3] == pytest.approx([0xD6 / 255, 0x27 / 255, 0x28 / 255]) for c in red)
    assert any("/slave/" in path for path, _ in window.colours)
    coloured = len(window.colours)
    viewer.update(q[clear], qs[clear])
    assert viewer.in_contact == frozenset()
    restored = [c for _, c in window.colours[coloured:]]
    assert len(restored) == coloured  # each part back to the slave's colour
    plain = PairViewer(m.master, m.slave, window=_Window())
    plain.update(q[deep], qs[deep])
    assert plain.in_contact == frozenset()
