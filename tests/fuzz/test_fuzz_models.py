"""Property-based tests of the models (issue 13): URDF texts through ``process_urdf`` and
``Hand``, MJCF snippets through ``mjcf_to_urdf`` (and the URDF it writes back through
``Hand``), the hand analysis on random valid trees, and the containment of model and mesh
references. For any input the answer is a result or a :class:`RetargetError`, never another
exception, never a hang (sizes are bounded), and nothing but ``note:`` lines reaches the
process's standard error (urdfdom's and MuJoCo's own lines are captured).

Seeded (tests/conftest.py): the ``ci`` profile runs 150 inputs per property in the normal
suite; ``RETARGET_FUZZ=1`` runs 20,000 per property, except the hand analysis, which takes
:data:`ANALYSIS_LONG` (2,000) in the long profile: one analysis costs about 30 ms, so 20,000
would take ten minutes.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import pytest
from hypothesis import event, given, settings
from hypothesis import strategies as st

from retarget.errors import RetargetError
from retarget.model.analysis import analyse_source
from retarget.model.descriptor import parse_descriptor
from retarget.model.hand import Hand
from retarget.model.mjcf import mjcf_to_urdf
from retarget.model.resources import (
    inside,
    mesh_problem,
    package_dirs,
    resolve_package_uri,
    urdf_dir,
)
from retarget.model.urdf_tree import locate_urdf, process_urdf

pytestmark = pytest.mark.fuzz

#: the long profile's budget for the hand analysis (see the module docstring)
ANALYSIS_LONG = 2_000
LONG = settings.default.max_examples > 1_000
T = TypeVar("T")

#: one folder for every generated file of this module (hypothesis runs many inputs per test)
WORK = Path(tempfile.mkdtemp(prefix="retarget-fuzz-models-"))
(WORK / "meshes").mkdir()
(WORK / "meshes" / "m.stl").write_bytes(b"fuzz".ljust(80, b" ") + b"\0\0\0\0")
(WORK / "package.xml").write_text("<package><name>fuzz</name></package>")


def _quiet(capfd: pytest.CaptureFixture[str]) -> None:
    """Nothing but ``note:`` lines on file descriptors 1 and 2 since the last call."""
    out, err = capfd.readouterr()
    assert out == "", out[:500]
    assert all(line.startswith("note: ") for line in err.splitlines()), err[:500]


def _total(call: Callable[[], T]) -> T | None:
    """``call()``, or None when it raised a RetargetError (any other exception fails)."""
    try:
        return call()
    except RetargetError as exc:
        text = str(exc)
        assert text and "\n" not in text.strip(), text[:500]
        event(f"refused: {type(exc).__name__}")
        return None


# ----------------------------------------------------------------------------- attribute text

ODD_NUMBERS = ["nan", "inf", "-inf", "1e999", "1e-999", "0x10", "1_0", "", " ", "abc", "1,5"]
ODD_NUMBERS += ["+.5", "5.", ".", "-", "1e", "NaN", "Infinity", "9" * 400, "0.5 0.5"]
NUMBER_TEXT = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.floats(-2.0, 2.0).map(repr),
    st.integers(-(10**30), 10**30).map(str),
    st.sampled_from(ODD_NUMBERS),
    st.text(max_size=12),
)


def vector_text(count: int, clean: bool = False) -> st.SearchStrategy[str]:
    """Text for a vector attribute: mostly ``count`` plain numbers, sometimes odd ones or
    another count."""
    good = st.lists(
        st.floats(-1.0, 1.0).map(lambda v: f"{v:.3f}"), min_size=count, max_size=count
    ).map(" ".join)
    if clean:  # positive, so masses, sizes and axes are valid too
        positive = st.floats(0.05, 1.0).map(lambda v: f"{v:.3f}")
        vectors = st.lists(positive, min_size=count, max_size=count).map(" ".join)
        return st.one_of(st.just(" ".join(["0.5"] * count)), vectors)
    return st.one_of(
        st.just(" ".join(["0.5"] * count)),
        good,
        good,
        st.lists(NUMBER_TEXT, min_size=count, max_size=count).map(" ".join),
        st.lists(NUMBER_TEXT, min_size=0, max_size=count + 2).map(" ".join),
    )


@st.composite
def attributes(draw: st.DrawFn, table: dict[str, int], clean: bool = False) -> str:
    """Some of ``table``'s attributes (name -> how many numbers), as XML attribute text."""
    names = draw(st.lists(st.sampled_from(sorted(table)), unique=True, max_size=len(table)))
    values = {name: draw(vector_text(table[name], clean)) for name in names}
    return "".join(f' {k}="{_escape(v)}"' for k, v in values.items())


def rare(draw: st.DrawFn, odds: int) -> bool:
    """True once in ``odds + 1`` draws, and False where hypothesis starts and shrinks to."""
    return draw(st.integers(0, odds)) == odds


def _escape(text: str) -> str:
    return (
        text.replace("&", "&amp;").replace('"', "&quot;").replace("<", "&lt;").replace(">", "&gt;")
    )


NAME = st.text(alphabet="abcdefgh_0123", min_size=1, max_size=4)
MESHES = st.sampled_from(
    [
        "package://../../x.stl",
        "package:///etc/hostname",
        "package://fuzz/meshes/m.stl",
        "package://fuzz//etc/passwd",
        "meshes/m.stl",
        "../meshes/m.stl",
        "../../../../etc/passwd",
        str(WORK / "meshes" / "m.stl"),
        f"file://{WORK / 'meshes' / 'm.stl'}",
        "/etc/hostname",
        "",
        "m.dae",
        "package://",
        "\x01",
    ]
)


@st.composite
def geometry(draw: st.DrawFn, clean: bool) -> str:
    shape = draw(
        st.sampled_from(["box", "sphere", "sphere", "cylinder", "capsule", "mesh", "unknown"])
    )
    table = {
        "box": {"size": 3},
        "sphere": {"radius": 1},
        "cylinder": {"radius": 1, "length": 1},
        "capsule": {"radius": 1, "length": 1},
        "mesh": {"scale": 3},
        "unknown": {"x": 1},
    }[shape]
    attrs = draw(attributes(table, clean))
    if shape == "mesh" and not rare(draw, 3):
        attrs += f' filename="{_escape(draw(MESHES))}"'
    origin = draw(st.one_of(st.just(""), attributes({"xyz": 3, "rpy": 3}, clean).map(_origin)))
    return f"{origin}<geometry><{shape}{attrs}/></geometry>"


def _origin(attrs: str) -> str:
    return f"<origin{attrs}/>"


@st.composite
def link(draw: st.DrawFn, name: str, clean: bool) -> str:
    parts = []
    if draw(st.booleans()):
        inertial = draw(attributes({"value": 1}, clean))
        moments = {k: 1 for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        inertia = draw(attributes(moments, clean))
        parts.append(f"<inertial><mass{inertial}/><inertia{inertia}/></inertial>")
    for tag in draw(st.lists(st.sampled_from(["visual", "collision"]), max_size=2)):
        named = f' name="{draw(NAME)}"' if draw(st.booleans()) else ""
        parts.append(f"<{tag}{named}>{draw(geometry(clean))}</{tag}>")
    return f'<link name="{_escape(name)}">{"".join(parts)}</link>'


JOINT_TYPES = st.sampled_from(
    ["revolute", "revolute", "prismatic", "continuous", "fixed", "floating", "planar", "foo", ""]
)


@st.composite
def joint(
    draw: st.DrawFn, name: str, parent: str, child: str, others: list[str], clean: bool
) -> str:
    kind = draw(JOINT_TYPES)
    parts = []
    if not rare(draw, 9):
        parts.append(f'<parent link="{_escape(parent)}"/>')
    if not rare(draw, 9):
        parts.append(f'<child link="{_escape(child)}"/>')
    if draw(st.booleans()):
        parts.append(_origin(draw(attributes({"xyz": 3, "rpy": 3}, clean))))
    if not rare(draw, 3):
        parts.append(f"<axis{draw(attributes({'xyz': 3}, clean))}/>")
    if not rare(draw, 6):
        good = ' lower="-0.5" upper="1" effort="1" velocity="1"'
        odd = attributes({"lower": 1, "upper": 1, "effort": 1, "velocity": 1}, clean)
        parts.append(f"<limit{draw(st.one_of(st.just(good), st.just(good), odd))}/>")
    if others and rare(draw, 3):
        leader = draw(st.sampled_from([*others, name, "missing"]))
        mimic = draw(attributes({"multiplier": 1, "offset": 1}, clean))
        parts.append(f'<mimic joint="{_escape(leader)}"{mimic}/>')
    if rare(draw, 5):
        parts.append(f"<dynamics{draw(attributes({'damping': 1, 'friction': 1}, clean))}/>")
    return f'<joint name="{_escape(name)}" type="{kind}">{"".join(parts)}</joint>'


@st.composite
def urdf_text(draw: st.DrawFn) -> tuple[str, list[str], list[str]]:
    """A URDF text (a random tree, sometimes with cycles, extra parents, unknown links,
    duplicates, missing parts, cut off or with junk in it) and its link and joint names."""
    n = draw(st.integers(2, 7))
    links = [f"l{k}" for k in range(n)]
    if rare(draw, 9):
        links.append(draw(st.sampled_from(links)))  # a duplicate name
    joints: list[str] = []
    clean = draw(st.booleans())  # every number plain and sane, or any text at all
    body = [draw(link(name, clean)) for name in links]
    for k in range(1, n):
        if rare(draw, 5):
            parent = draw(st.sampled_from([*links, "ghost"]))
        else:
            parent = links[draw(st.integers(0, k - 1))]
        name = f"j{k}"
        body.append(draw(joint(name, parent, links[k], list(joints), clean)))
        joints.append(name)
    if rare(draw, 5):  # a cycle or a second parent
        a, b = draw(st.sampled_from(links)), draw(st.sampled_from(links))
        body.append(draw(joint("loop", a, b, list(joints), clean)))
        joints.append("loop")
    text = '<?xml version="1.0"?>\n<robot name="fuzz">' + "".join(body) + "</robot>"
    mutation = draw(st.integers(0, 29))
    if mutation == 27:  # cut off
        text = text[: draw(st.integers(0, len(text)))]
    elif mutation == 28:  # junk spliced in
        at = draw(st.integers(0, len(text)))
        text = text[:at] + draw(st.text(max_size=20)) + text[at:]
    elif mutation == 29:  # not a URDF at all
        text = draw(st.one_of(st.text(max_size=200), st.sampled_from(["<sdf/>", "<mujoco/>", ""])))
    return text, links, joints


def _descriptor(
    text: str, links: list[str], joints: list[str], draw: st.DrawFn, tags: dict[str, str]
) -> Any:
    path = WORK / "urdf" / "fuzz.urdf"
    path.parent.mkdir(exist_ok=True)
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    data: dict[str, Any] = {"name": "fuzz", "urdf": str(path), "joints": tags}
    if draw(st.booleans()):
        data["root_link"] = draw(st.sampled_from([*links, "nowhere"]))
    if draw(st.booleans()):
        palm = draw(st.sampled_from([*links, *joints]))
        data["frames"] = {"palm": palm}
        if draw(st.booleans()):
            data["frames"] = {
                "palm": {"name": draw(st.sampled_from([palm, "palm"])), "parent": palm}
            }
    return parse_descriptor(data, source=WORK / "fuzz.toml")


@given(data=st.data())
def test_any_urdf_text_gives_a_hand_or_one_error(
    data: st.DataObject, capfd: pytest.CaptureFixture[str]
) -> None:
    text, links, joints = data.draw(urdf_text())
    untagged = _total(lambda: _descriptor(text, links, joints, data.draw, {}))
    if untagged is None:
        return
    source = _total(lambda: process_urdf(untagged))
    if source is not None:
        # tag what the tree actuates (sometimes a joint more or less), then build the hand
        tags = dict.fromkeys(source.actuated_joints, "curl")
        if rare(data.draw, 5):
            tags[data.draw(st.sampled_from([*joints, "ghost"]))] = "spread"
        fields = {**_fields(untagged), "joints": tags}
        descriptor = _total(lambda: parse_descriptor(fields, source=WORK / "fuzz.toml"))
        hand = _total(lambda: Hand(descriptor, source)) if descriptor is not None else None
        if hand is not None:
            event("a hand")
            placements = hand.frame_placements(hand.origin, [source.root_link])
            assert np.all(np.isfinite(placements))
            assert np.all(hand.lower <= hand.upper)
    _quiet(capfd)


def _fields(descriptor: Any) -> dict[str, Any]:
    """The descriptor table of a parsed descriptor (urdf, root link, palm)."""
    fields: dict[str, Any] = {"name": descriptor.name, "urdf": descriptor.urdf}
    if descriptor.root_link is not None:
        fields["root_link"] = descriptor.root_link
    palm = descriptor.palm
    if palm is not None:
        fields["frames"] = {
            "palm": {"name": palm.name, "parent": palm.parent} if palm.added else palm.name
        }
    return fields


# ----------------------------------------------------------------------------- MJCF snippets

MJCF_JOINTS = st.sampled_from(["hinge", "slide", "hinge", "ball", "free", "bogus"])


@st.composite
def mjcf_body(draw: st.DrawFn, depth: int, counter: list[int], clean: bool) -> str:
    """A body with joints (none on the root, mostly), geoms, maybe a site, and children."""
    counter[0] += 1
    name = "" if rare(draw, 4) else f"b{counter[0]}"
    attrs = f' name="{name}"' if name else ""
    orientation = draw(st.sampled_from([{}, {"quat": 4}, {"euler": 3}]))
    attrs += draw(attributes({"pos": 3, **orientation}, clean))
    parts = []
    for k in range(draw(st.integers(1, 2)) if depth and not rare(draw, 5) else 0):
        kind = draw(MJCF_JOINTS)
        jattrs = draw(attributes({"axis": 3, "pos": 3, "ref": 1}, clean))
        span = ' range="-0.5 1"' if clean or not rare(draw, 2) else draw(attributes({"range": 2}))
        limited = draw(st.sampled_from(["", ' limited="true"', ' limited="false"']))
        jname = "" if rare(draw, 3) else f' name="j{counter[0]}_{k}"'
        parts.append(f'<joint type="{kind}"{jname}{jattrs}{span}{limited}/>')
    for _ in range(draw(st.integers(1, 2))):
        gtype = draw(
            st.sampled_from(["sphere", "box", "capsule", "cylinder", "ellipsoid", "plane"])
        )
        size = {"sphere": 1, "capsule": 2, "cylinder": 2, "plane": 3}.get(gtype, 3)
        extent = f' size="{" ".join(["0.02"] * size)}"'
        if rare(draw, 2):
            extent = f' size="{_escape(draw(vector_text(size, clean)))}"'
        gattrs = draw(attributes({"pos": 3, "rgba": 4}, clean))
        parts.append(f'<geom type="{gtype}"{extent}{gattrs}/>')
    if rare(draw, 3):
        parts.append(f'<site name="s{counter[0]}"{draw(attributes({"pos": 3}, clean))}/>')
    if depth < 3:
        for _ in range(draw(st.integers(1 if depth == 0 else 0, 2))):
            parts.append(draw(mjcf_body(depth + 1, counter, clean)))
    return f"<body{attrs}>{''.join(parts)}</body>"


@st.composite
def mjcf_text(draw: st.DrawFn) -> str:
    counter = [0]
    clean = draw(st.booleans())
    count = draw(st.integers(1, 2))
    bodies = "".join(draw(mjcf_body(0, counter, clean)) for _ in range(count))
    angle = draw(st.sampled_from(["", '<compiler angle="degree"/>', '<compiler angle="radian"/>']))
    equality = ""
    if draw(st.booleans()):
        a, b = draw(st.integers(1, 4)), draw(st.integers(1, 4))
        poly = draw(vector_text(5, clean))
        equality = (
            f'<equality><joint joint1="j{a}_0" joint2="j{b}_0" polycoef="{_escape(poly)}"/>'
            "</equality>"
        )
    text = f"<mujoco>{angle}<worldbody>{bodies}</worldbody>{equality}</mujoco>"
    if rare(draw, 14):
        text = text[: draw(st.integers(0, len(text)))]
    return text


@given(text=mjcf_text())
def test_any_mjcf_snippet_gives_a_urdf_or_one_error(
    text: str, capfd: pytest.CaptureFixture[str]
) -> None:
    path = WORK / "snippet.xml"
    path.write_text(text)
    urdf = _total(lambda: mjcf_to_urdf(path, "hand 'fuzz'"))
    if urdf is not None:
        event("converted")
        converted = WORK / "converted.urdf"
        converted.write_text(urdf)
        descriptor = parse_descriptor(
            {"name": "fuzz", "urdf": str(converted), "joints": {}}, source=WORK / "fuzz.toml"
        )
        source = _total(lambda: process_urdf(descriptor))
        if source is not None:
            tagged = parse_descriptor(
                {
                    "name": "fuzz",
                    "urdf": str(converted),
                    "joints": dict.fromkeys(source.actuated_joints, "curl"),
                },
                source=WORK / "fuzz.toml",
            )
            if _total(lambda: Hand(tagged, source)) is not None:
                event("an MJCF hand")
    _quiet(capfd)


# ----------------------------------------------------------------------------- the analysis


@st.composite
def valid_tree(draw: st.DrawFn) -> str:
    """A small valid hand: 2..6 links, revolute or prismatic joints with sane limits, boxes
    and spheres at random offsets, sometimes a mimic joint."""
    n = draw(st.integers(2, 6))
    small = st.floats(-0.1, 0.1, allow_nan=False).map(lambda v: f"{v:.4f}")
    angle = st.floats(-3.0, 3.0, allow_nan=False).map(lambda v: f"{v:.4f}")
    links, joints, moving = [], [], []
    for k in range(n):
        shapes = ""
        for _ in range(draw(st.integers(0, 2))):
            xyz = " ".join(draw(st.lists(small, min_size=3, max_size=3)))
            shape = draw(
                st.sampled_from(['<box size="0.01 0.02 0.03"/>', '<sphere radius="0.01"/>'])
            )
            shapes += f'<collision><origin xyz="{xyz}"/><geometry>{shape}</geometry></collision>'
        links.append(f'<link name="l{k}">{shapes}</link>')
    for k in range(1, n):
        parent = draw(st.integers(0, k - 1))
        kind = draw(st.sampled_from(["revolute", "revolute", "prismatic", "fixed"]))
        xyz = " ".join(draw(st.lists(small, min_size=3, max_size=3)))
        rpy = " ".join(draw(st.lists(angle, min_size=3, max_size=3)))
        axis = draw(st.sampled_from(["1 0 0", "0 1 0", "0 0 1", "0.6 0.8 0"]))
        low = draw(st.floats(-1.5, 0.0))
        high = low + draw(st.floats(0.0, 2.0))
        body = f'<origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="{axis}"/>'
        body += f'<limit lower="{low:.4f}" upper="{high:.4f}" effort="1" velocity="1"/>'
        if kind != "fixed" and moving and rare(draw, 4):
            body += f'<mimic joint="{draw(st.sampled_from(moving))}" multiplier="0.5"/>'
        elif kind != "fixed":
            moving.append(f"j{k}")
        joints.append(
            f'<joint name="j{k}" type="{kind}"><parent link="l{parent}"/><child link="l{k}"/>'
            f"{body}</joint>"
        )
    return f'<robot name="tree">{"".join(links)}{"".join(joints)}</robot>'


@settings(max_examples=ANALYSIS_LONG if LONG else settings.default.max_examples)
@given(text=valid_tree())
def test_the_analysis_of_any_small_valid_tree_gives_a_result_or_one_error(
    text: str, capfd: pytest.CaptureFixture[str]
) -> None:
    path = WORK / "tree.urdf"
    path.write_text(text)
    descriptor = parse_descriptor(
        {"name": "tree", "urdf": str(path), "joints": {}}, source=WORK / "tree.toml"
    )
    source = _total(lambda: process_urdf(descriptor))
    if source is not None:
        analysis = _total(lambda: analyse_source(source, "tree"))
        if analysis is not None:
            event("analysed")
            numbers = [*analysis.palm_xyz, *analysis.palm_rpy, *analysis.origin.values()]
            assert all(math.isfinite(v) for v in numbers), analysis
    _quiet(capfd)


# ----------------------------------------------------------------------------- containment

PATH_TEXT = st.lists(
    st.sampled_from(["..", ".", "", "etc", "passwd", "urdf", "sdh8.urdf", "a" * 300, "\x00", "~"]),
    max_size=8,
).map("/".join)


@given(st.sampled_from(["retarget:", "example-robot-data:", "package://", ""]), PATH_TEXT)
def test_a_model_reference_resolves_inside_its_folder_or_not_at_all(scheme: str, rest: str) -> None:
    fields = {"name": "ref", "urdf": (scheme + rest) or "x", "joints": {}}
    descriptor = _total(lambda: parse_descriptor(fields, source=WORK / "ref.toml"))
    if descriptor is None:
        return
    located = _total(lambda: locate_urdf(descriptor))
    if located is not None and scheme == "retarget:":
        assert inside(located, urdf_dir())


@given(
    st.one_of(MESHES, PATH_TEXT, PATH_TEXT.map(lambda p: "package://" + p), st.text(max_size=40))
)
def test_a_mesh_uri_resolves_inside_the_models_folders_or_not_at_all(uri: str) -> None:
    urdf = WORK / "urdf" / "probe.urdf"
    dirs = package_dirs(urdf, f'<mesh filename="{uri}"/><mesh filename="package://fuzz/m"/>')
    assert all(os.path.isabs(d) for d in dirs)
    found = resolve_package_uri(uri, dirs)
    problem = mesh_problem(uri, dirs)
    if found is not None:
        assert Path(found).is_file()
        if not Path(uri.removeprefix("file://")).is_absolute():
            assert any(inside(Path(found), d) for d in dirs), (uri, found)
        if problem is None:
            assert any(inside(Path(found), d) for d in dirs), (uri, found)
    if problem is not None:
        event(f"refused: {' '.join(problem.split(' ')[:3])}")
