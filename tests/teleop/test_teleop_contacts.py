"""Contact measures in the loop's statistics: sampled at a low rate, equal to measuring the
sampled commands directly, in the summary and the saved statistics; "not measured" for a
slave without collision geometry."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import TeleopError
from retarget.model.contact import HandContacts
from retarget.teleop import CallbackSink, SessionOptions, SyntheticSource, TeleopLoop, build_session
from retarget.teleop.bimanual_session import load_bimanual_file
from retarget.teleop.contacts import ContactMonitor
from retarget.teleop.keep_apart import avoids_collisions
from retarget.teleop.safety import Safety, SafetyConfig


def test_sampled_measures_match_the_commands_measured_directly() -> None:
    m = retarget.mapping("human", "allegro")
    commands: list[np.ndarray] = []
    sink = CallbackSink(lambda c: commands.append(c.q.copy()))
    loop = TeleopLoop(m, SyntheticSource(m.master), [sink], rate=200, contact_rate=40)
    stats = loop.run(max_steps=400, handle_signals=False)
    contacts = stats.contacts
    assert contacts is not None and loop.contacts is not None and loop.contacts.every == 5
    sampled = commands[::5]
    assert contacts.samples == len(sampled) == 80
    direct = HandContacts(m.slave)
    depths, gaps = [], []
    for q in sampled:
        direct.update(q)
        depths.append(direct.penetration()[0] * 1e3)
        gaps.append(min(direct.pinch_gaps().values()) * 1e3)
    assert contacts.penetration_max_mm == pytest.approx(max(depths), abs=1e-9)
    assert contacts.penetration_over == sum(d > 1.0 for d in depths)
    assert contacts.pinch_gap_min_mm == pytest.approx(min(gaps), abs=1e-9)
    assert contacts.pinch_gap_last_mm == pytest.approx(gaps[-1], abs=1e-9)
    assert max(depths) > 1.0  # the synthetic grasps do press the Allegro's fingers together
    assert "deepest self-penetration" in stats.summary()


def test_contacts_are_saved_with_the_recording(tmp_path: Path) -> None:
    path = tmp_path / "run.csv"
    options = SessionOptions(slave="allegro", rate=100, record=str(path), contact_rate=25)
    stats = build_session(options).run(max_steps=40, handle_signals=False)
    saved = json.loads((tmp_path / "run.csv.stats.json").read_text())["contacts"]
    assert saved["available"] is True and saved["samples"] == 10
    assert saved["sample_rate_hz"] == 25.0
    assert stats.contacts is not None
    assert saved["penetration_max_mm"] == round(stats.contacts.penetration_max_mm, 4)


def test_a_slave_without_collision_geometry_says_so() -> None:
    options = SessionOptions(slave="sdh8", rate=100)
    stats = build_session(options).run(max_steps=5, handle_signals=False)
    assert stats.to_json()["contacts"] == {
        "available": False,
        "reason": "sdh8 has no collision geometry",
    }
    assert "contacts: not measured (sdh8 has no collision geometry)" in stats.summary()


def test_contact_sampling_can_be_turned_off_and_is_checked() -> None:
    stats = build_session(SessionOptions(slave="allegro", contact_rate=0)).run(
        max_steps=3, handle_signals=False
    )
    assert stats.contacts is None and stats.to_json()["contacts"] is None
    with pytest.raises(TeleopError, match="--contact-rate -1: give samples per second >= 0"):
        SessionOptions(slave="allegro", contact_rate=-1)
    with pytest.raises(TeleopError, match="--contact-rate nan"):
        ContactMonitor(retarget.load_hand("allegro"), 100.0, float("nan"))


def test_a_session_with_the_contact_post_step_keeps_the_fingers_apart() -> None:
    """``avoid_collisions`` (``teleop --avoid-collisions``) reaches the mapping: the synthetic
    grasps that press the Allegro's fingers together stay out of collision."""

    def deepest(**contact: bool) -> float:
        options = SessionOptions(
            slave="allegro", source="synthetic", rate=200, contact_rate=200, **contact
        )
        stats = build_session(options).run(max_steps=400, handle_signals=False)
        assert stats.contacts is not None and stats.contacts.samples == 400
        return stats.contacts.penetration_max_mm

    assert SessionOptions(slave="allegro").mapping_options == {}
    assert deepest(avoid_collisions=False) > 1.0
    assert deepest(avoid_collisions=True, pinch=False) <= 1.0


def test_session_files_take_the_contact_options(tmp_path: Path) -> None:
    path = tmp_path / "s.toml"
    path.write_text(
        '[left]\nmaster = "human_left"\nslave = "allegro_left"\navoid_collisions = true\n'
        '[right]\nslave = "allegro"\npinch = false\n'
    )
    options = load_bimanual_file(path)
    assert options.left.mapping_options == {"avoid_collisions": True}
    assert options.right.mapping_options == {"pinch": False}
    path.write_text('[left]\nslave = "allegro_left"\npinch = "yes"\n[right]\nslave = "allegro"\n')
    with pytest.raises(TeleopError, match=r"\[left\]: 'pinch' must be true or false, got 'yes'"):
        load_bimanual_file(path)


def test_teleop_takes_the_contact_options_on_the_command_line(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ["teleop", "--to", "allegro", "--source", "synthetic", "--duration", "1", "--quiet"]
    assert main([*args, "--contact-rate", "100", "--avoid-collisions", "--no-pinch"]) == 0
    out = capsys.readouterr().out
    assert "deepest self-penetration 0.00 mm" in out and "0 samples > 1 mm" in out


def test_the_loop_guards_commands_when_the_mapping_avoids_collisions() -> None:
    plain = retarget.mapping("human", "allegro")
    assert not avoids_collisions(plain)
    assert avoids_collisions(retarget.mapping("human", "allegro", avoid_collisions=True))
    assert avoids_collisions(retarget.mapping("human", "allegro", "fingertip"))
    assert not avoids_collisions(
        retarget.mapping("human", "allegro", "fingertip", avoid_collisions=False)
    )
    guarded = TeleopLoop(
        retarget.mapping("human", "allegro", avoid_collisions=True), SyntheticSource(plain.master)
    )
    assert guarded.collision_guard is not None
    assert TeleopLoop(plain, SyntheticSource(plain.master)).collision_guard is None


def test_a_replaced_command_keeps_the_velocity_limit() -> None:
    slave = retarget.load_hand("allegro")
    safety = Safety(slave, SafetyConfig())
    start = safety.command.copy()
    safety.step(start, 0.0, 0.0)
    safety.step(np.asarray(slave.upper), 0.01, 0.01)  # far: the velocity limit applies
    reach = safety.velocity * 0.01
    held = safety.replace_command(np.asarray(slave.lower))  # a pose far the other way
    np.testing.assert_allclose(held, np.maximum(start - reach, slave.lower))
    np.testing.assert_array_equal(safety.command, held)


def test_a_non_finite_replacement_is_refused_and_counted() -> None:
    slave = retarget.load_hand("allegro")
    safety = Safety(slave, SafetyConfig())
    held = safety.step(safety.command.copy(), 0.0, 0.0)
    kept = safety.replace_command(np.full(slave.n, np.nan))
    np.testing.assert_array_equal(kept, held)
    assert np.isfinite(safety.command).all()
    assert safety.rejected["command_non_finite"] == 1


def _guard_calls(loop: TeleopLoop) -> list[np.ndarray]:
    """The commands the loop's collision guard is asked about (recorded as it runs)."""
    guard = loop.collision_guard
    assert guard is not None
    asked: list[np.ndarray] = []
    apart = guard.apart

    def recording(command: np.ndarray) -> np.ndarray | None:
        asked.append(command.copy())
        return apart(command)

    guard.apart = recording  # type: ignore[method-assign]
    return asked


def test_the_guard_checks_only_commands_the_mapping_did_not_make() -> None:
    """A command equal to the mapping's own output is clear by the mapping's avoidance (not
    checked again); one the velocity limit holds back between targets is checked."""
    m = retarget.mapping("human", "allegro", avoid_collisions=True)
    free = TeleopLoop(m, SyntheticSource(m.master), rate=200)
    outputs: list[np.ndarray] = []
    mapped = free.mapping.map

    def keep(q: np.ndarray) -> object:
        result = mapped(q)
        outputs.append(np.asarray(result.q, dtype=float).copy())
        return result

    free.mapping.map = keep  # type: ignore[method-assign]
    asked = _guard_calls(free)
    commands: list[np.ndarray] = []
    free.sinks.append(CallbackSink(lambda c: commands.append(c.q.copy())))
    free.run(max_steps=30, handle_signals=False)
    for command, output in zip(commands, outputs):
        if not np.array_equal(command, output):
            assert any(np.array_equal(command, a) for a in asked)
    assert len(asked) < len(commands)  # the held first pose is the mapping's own: skipped
    slow = TeleopLoop(
        retarget.mapping("human", "allegro", avoid_collisions=True),
        SyntheticSource(m.master, hold=0.0, move=0.3),  # moving from the first tick
        rate=200,
        safety=SafetyConfig(velocity_scale=0.02),
    )
    held_back = _guard_calls(slow)
    slow.run(max_steps=30, handle_signals=False)
    assert len(held_back) >= 25  # the command lags the targets: checked on nearly every tick


def test_a_failing_guard_is_switched_off_with_a_warning() -> None:
    m = retarget.mapping("human", "allegro", avoid_collisions=True)
    # a slow command: it lags the targets, so the guard checks it
    loop = TeleopLoop(
        m,
        SyntheticSource(m.master, hold=0.0, move=0.3),
        rate=200,
        safety=SafetyConfig(velocity_scale=0.02),
    )
    assert loop.collision_guard is not None

    def broken(command: np.ndarray) -> np.ndarray:
        raise RuntimeError("solver exploded")

    guard = loop.collision_guard
    guard.moved = 3  # commands it moved before failing: still counted in the summary
    guard.apart = broken  # type: ignore[method-assign]
    stats = loop.run(max_steps=20, handle_signals=False)
    assert loop.collision_guard is None and stats.steps == 20
    assert any("collision guard failed and is off" in w for w in stats.warnings)
    assert stats.kept_apart == 3
