"""Joint mapping: the shipped tables, the arithmetic, clamping, and table validation errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.errors import InputError, MappingError
from retarget.mappings.joint import JointMapping
from retarget.mappings.joint_table import load_table, table_pairs
from retarget.model.resources import joint_maps_dir
from retarget.model.subspace import parse_tag

SHIPPED = sorted(p.stem for p in joint_maps_dir().glob("*__*.toml"))


def test_the_required_tables_ship() -> None:
    assert {"human__sdh8", "human__sdh", "human__allegro", "human__dex3"} <= set(SHIPPED)
    assert "human -> sdh8" in table_pairs([joint_maps_dir()])


@pytest.mark.parametrize("stem", SHIPPED)
def test_shipped_table_maps_the_master_origin_onto_the_slave_origin(stem: str) -> None:
    master, slave = stem.split("__")
    m = retarget.mapping(master, slave, method="joint")
    result = m.map(m.master.origin)
    np.testing.assert_allclose(result.q, m.slave.origin, atol=1e-12)
    assert result.clamped == 0


@pytest.mark.parametrize("stem", SHIPPED)
def test_shipped_table_signs_agree_with_the_tags(stem: str) -> None:
    """Where master and slave joint are tagged on the same axis, a positive master motion
    along the axis must move the slave positively along it too."""
    master, slave = stem.split("__")
    m = retarget.mapping(master, slave, method="joint")
    for entry in m.table.entries:
        axis_m, sign_m = parse_tag(m.master.tags[m.master.joint_names.index(entry.master)])
        axis_s, sign_s = parse_tag(m.slave.tags[m.slave.joint_names.index(entry.slave)])
        if axis_m is not None and axis_m == axis_s:
            assert sign_m * sign_s * entry.gain > 0, entry


def test_table_one_of_the_paper() -> None:
    table = load_table(joint_maps_dir() / "human__sdh8.toml")
    sources = {e.slave: e.master for e in table.entries}
    assert sources == {
        "f0_prox": "thumb_abduction",  # thumb adduction -> thumb proximal
        "f0_dist": "thumb_ip",  # thumb distal -> thumb distal
        "f1_ad": "index_abduction",  # index/middle adduction -> finger 1 adduction
        "f2_ad": "index_abduction",  # ... and finger 2 adduction
        "f1_prox": "index_mcp",  # index proximal -> finger 1 proximal
        "f1_dist": "index_pip",  # index medial -> finger 1 distal
        "f2_prox": "middle_mcp",  # middle proximal -> finger 2 proximal
        "f2_dist": "middle_pip",  # middle medial -> finger 2 distal
    }
    adduction = next(e for e in table.entries if e.slave == "f0_prox")
    assert adduction.sign == -1  # adduction is minus abduction


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


HEADER = 'master = "human"\nslave = "sdh8"\n\n[joints]\n'


def test_arithmetic_unmapped_joints_stay_at_origin_and_clamps_are_counted(tmp_path: Path) -> None:
    table = _write(
        tmp_path / "t.toml",
        HEADER + 'f1_prox = { from = "index_mcp", sign = -1, scale = 2.0, offset = 0.1 }\n',
    )
    m = retarget.mapping("human", "sdh8", method="joint", table=table)
    human = m.master
    q = np.tile(human.origin, (3, 1))
    col = human.joint_names.index("index_mcp")
    q[:, col] = [0.0, 0.3, 1.5]  # the last one gives -2.9 rad, below f1_prox's -pi/2
    result = m.map(q)
    f1 = m.slave.joint_names.index("f1_prox")
    np.testing.assert_allclose(result.q[:, f1], [0.1, -0.5, m.slave.lower[f1]])
    others = [i for i in range(m.slave.n) if i != f1]
    np.testing.assert_array_equal(result.q[:, others], np.tile(m.slave.origin[others], (3, 1)))
    assert (result.clamped, result.clamped_frames) == (1, 1)
    assert m(q[0]).shape == (m.slave.n,)


def test_short_form_entry_copies_the_angle(tmp_path: Path) -> None:
    table = _write(tmp_path / "t.toml", HEADER + 'f0_dist = "thumb_ip"\n')
    m = JointMapping(retarget.load_hand("human"), retarget.load_hand("sdh8"), table=table)
    q = np.array(m.master.origin)
    q[m.master.joint_names.index("thumb_ip")] = 0.4
    assert m(q)[m.slave.joint_names.index("f0_dist")] == pytest.approx(0.4)


@pytest.mark.parametrize(
    ("body", "match"),
    [
        (
            'f1_prox = { from = "index_mpc" }\n',
            r"t\.toml: field 'joints\.f1_prox\.from': unknown master joint 'index_mpc' of hand "
            r"'human' \(did you mean 'index_mcp'.*master joints: wrist_pitch",
        ),
        (
            'f9_prox = { from = "index_mcp" }\n',
            r"field 'joints\.f9_prox': unknown slave joint 'f9_prox' of hand 'sdh8'.*slave "
            r"joints: f0_prox, f0_dist, f1_ad",
        ),
        (
            'f1_prox = { from = "index_mcp" }\nf1_dist = "index_pip"\nf1_prox = "middle_mcp"\n',
            r"field 'joints\.f1_prox': slave joint 'f1_prox' is set twice \(lines 5 and 7\)",
        ),
        (
            'f1_prox = { from = "index_mcp", gain = 2 }\n',
            r"field 'joints\.f1_prox\.gain': unknown field.*; valid fields: from, sign, scale, offset",
        ),
        (
            'f1_prox = { from = "index_mcp", sign = 2 }\n',
            r"field 'joints\.f1_prox\.sign': must be 1 or -1",
        ),
        (
            'f1_prox = { from = "index_mcp", scale = -1.0 }\n',
            r"field 'joints\.f1_prox\.scale': must be > 0 \(put the direction in 'sign'\)",
        ),
        (
            'f1_prox = { from = "index_mcp", offset = "a" }\n',
            r"field 'joints\.f1_prox\.offset': expected a finite number",
        ),
        ("f1_prox = 3\n", r"field 'joints\.f1_prox': expected a master joint name or a table"),
        ("", r"field 'joints': expected a table of slave joints"),
    ],
)
def test_table_errors_name_file_field_and_choices(tmp_path: Path, body: str, match: str) -> None:
    table = _write(tmp_path / "t.toml", HEADER + body)
    with pytest.raises(MappingError, match=match):
        retarget.mapping("human", "sdh8", method="joint", table=table)


def test_unknown_top_level_field_and_wrong_pair(tmp_path: Path) -> None:
    table = _write(tmp_path / "t.toml", 'mastr = "human"\n' + HEADER + 'f0_dist = "thumb_ip"\n')
    with pytest.raises(MappingError, match=r"field 'mastr': unknown field \(did you mean 'master'"):
        retarget.mapping("human", "sdh8", method="joint", table=table)
    table = _write(tmp_path / "u.toml", HEADER + 'f0_dist = "thumb_ip"\n')
    with pytest.raises(
        MappingError,
        match=r"field 'slave': the table is for 'human' -> 'sdh8', but the mapping is 'human' -> 'sdh'",
    ):
        retarget.mapping("human", "sdh", method="joint", table=table)


def test_mimic_slave_joint_is_rejected(tmp_path: Path) -> None:
    table = _write(
        tmp_path / "t.toml",
        'master = "human"\nslave = "sdh"\n[joints]\nf2_ad = "index_abduction"\n',
    )
    with pytest.raises(
        MappingError, match=r"'f2_ad' is a mimic joint of hand 'sdh' \(it follows 'knuckle'\)"
    ):
        retarget.mapping("human", "sdh", method="joint", table=table)


def test_missing_table_file_and_invalid_toml(tmp_path: Path) -> None:
    with pytest.raises(MappingError, match=r"joint table .*nope\.toml: file not found"):
        retarget.mapping("human", "sdh8", method="joint", table=tmp_path / "nope.toml")
    bad = _write(tmp_path / "bad.toml", "master = \n")
    with pytest.raises(MappingError, match=r"bad\.toml: not valid TOML"):
        retarget.mapping("human", "sdh8", method="joint", table=bad)


def test_a_pair_without_a_table_gets_one_from_the_joints_roles() -> None:
    m = retarget.mapping("sdh8", "allegro", method="joint")
    assert m.table.source is None and "generated from the joints' roles" in m.table.description
    by_slave = {e.slave: e.master for e in m.table.entries}
    # finger for finger, role for role: the thumb's last joint drives the thumb's last joint
    assert by_slave["joint_15.0"] == "f0_dist"
    # a table file, when there is one, still wins
    assert retarget.mapping("human", "sdh8", method="joint").table.source is not None


def test_tables_are_found_in_registry_folders(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = tmp_path / "reg" / "joint_maps"
    folder.mkdir(parents=True)
    _write(
        folder / "sdh8__sdh.toml",
        'master = "sdh8"\nslave = "sdh"\n[joints]\nknuckle = "f1_ad"\nf1_prox = "f1_prox"\n',
    )
    m = retarget.mapping("sdh8", "sdh", method="joint", table_registry=[tmp_path / "reg"])
    assert m.table.source == folder / "sdh8__sdh.toml"
    monkeypatch.setenv("RETARGET_REGISTRY", str(tmp_path / "reg"))
    m = retarget.mapping("sdh8", "sdh", method="joint")
    q = m.master.origin.copy()
    q[m.master.joint_names.index("f1_ad")] = 0.5
    assert m(q)[m.slave.joint_names.index("knuckle")] == pytest.approx(0.5)
    # a shipped table can be shadowed by a user one
    _write(folder / "human__sdh8.toml", HEADER + 'f0_dist = "thumb_ip"\n')
    assert len(retarget.mapping("human", "sdh8", method="joint").table.entries) == 1


def test_non_finite_input_is_an_input_error() -> None:
    m = retarget.mapping("human", "sdh8", method="joint")
    q = np.array(m.master.origin)
    q[3] = np.nan
    with pytest.raises(InputError, match=r"non-finite value .* joint 'thumb_abduction'"):
        m.map(q)
    with pytest.raises(InputError, match=r"expected 23 values per frame"):
        m.map(np.zeros(22))
