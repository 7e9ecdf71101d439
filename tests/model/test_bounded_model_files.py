"""Issue 13, the model files: descriptors, joint tables, device layouts, the authors' XML and
registry folders are read within stated limits; every violation is one short error."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

import retarget
from retarget.errors import (
    DescriptorError,
    LayoutError,
    MappingError,
    RegistryError,
    RetargetError,
    UnknownHandError,
    XmlImportError,
)
from retarget.mappings.joint_table import load_table
from retarget.model.descriptor import descriptor_to_toml, load_descriptor, parse_descriptor
from retarget.model.registry import find_descriptor, list_hands, registry_folders
from retarget.model.resources import robots_dir
from retarget.model.xml_import import import_xml, parse_xml
from retarget.teleop.devices.layouts import load_layout

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

HUGE = "1" + "0" * 400  # 10**400: an OverflowError traceback before
DIGITS = "9" * 5000  # over Python's 4300-digit limit: a ValueError traceback before
SDH8 = (robots_dir() / "sdh8.toml").read_text()
TABLE = 'master = "human"\nslave = "sdh8"\n[joints]\n'
LAYOUT = 'name = "t"\nhand = "human"\nunit = "rad"\ncolumns = ["a"]\n'


def short(exc: BaseException) -> str:
    text = str(exc)
    assert "\n" not in text and len(text) < 700, text[:300]
    return text


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ----------------------------------------------------------------------------- descriptors
@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (("f0_prox = -0.45", f"f0_prox = {HUGE}"), r"field 'origin.f0_prox': .*401 digits"),
        (("f0_prox = -0.45", f"f0_prox = {DIGITS}"), r"not valid TOML: Exceeds the limit"),
        (("f0_prox = -0.45", "f0_prox = inf"), r"field 'origin.f0_prox': inf is not a finite"),
        (("f0_prox = -0.45", "f0_prox = 1e13"), r"is not a finite number within \+-1e12"),
        (("scale = 1.5", f"scale = {HUGE}"), r"field 'fingertip.scale'"),
        (("f0_prox = -0.45", "f0_prox = " + "[" * 600 + "]" * 600), r"nested deeper than 32"),
    ],
)
def test_descriptor_numbers_are_bounded(
    tmp_path: Path, edit: tuple[str, str], message: str
) -> None:
    assert edit[0] in SDH8
    path = write(tmp_path, "sdh8.toml", SDH8.replace(edit[0], edit[1], 1))
    with pytest.raises(DescriptorError, match=message) as caught:
        load_descriptor(path)
    short(caught.value)


def test_descriptor_values_are_quoted_short(tmp_path: Path) -> None:
    text = SDH8.replace('side = "right"', f'side = "{"r" * 100_000}"', 1)
    with pytest.raises(DescriptorError, match=r"field 'side': 'rrr.*100,000 characters") as e:
        load_descriptor(write(tmp_path, "sdh8.toml", text))
    short(e.value)
    text = SDH8.replace("[joints]", f'[joints]\n{"j" * 50_000} = "curl"', 1)
    write(tmp_path, "sdh8.toml", text)
    with pytest.raises(RetargetError) as e:
        retarget.load_hand("sdh8", registry=tmp_path)
    short(e.value)


def test_descriptor_over_4_mib_is_refused(tmp_path: Path) -> None:
    path = write(tmp_path, "big.toml", SDH8 + "#" * (4 * 2**20))
    with pytest.raises(DescriptorError, match=r"bytes; a descriptor \(TOML\) may have at most"):
        load_descriptor(path)


# ----------------------------------------------------------------------------- joint tables
@pytest.mark.parametrize(
    ("entry", "message"),
    [
        (f'f0_dist = {{ from = "thumb_ip", offset = {HUGE} }}', r"joints.f0_dist.offset'.*401 dig"),
        (f'f0_dist = {{ from = "thumb_ip", scale = {DIGITS} }}', r"not valid TOML: Exceeds"),
        ('f0_dist = { from = "thumb_ip", scale = nan }', r"joints.f0_dist.scale': nan is not"),
        ('f0_dist = { from = "thumb_ip", sign = -1e300 }', r"joints.f0_dist.sign'"),
        (f'"{"k" * 100_000}" = "thumb_ip"', r"unknown slave joint 'kkk.*100,000 characters"),
    ],
)
def test_joint_table_numbers_are_bounded(tmp_path: Path, entry: str, message: str) -> None:
    path = write(tmp_path, "human__sdh8.toml", TABLE + entry + "\n")
    with pytest.raises(MappingError, match=message) as caught:
        retarget.mapping("human", "sdh8", method="joint", table=path)
    short(caught.value)


def test_joint_table_structure_is_bounded(tmp_path: Path) -> None:
    path = write(tmp_path, "t.toml", TABLE + "x = " + "[" * 2000 + "]" * 2000 + "\n")
    with pytest.raises(MappingError, match=r"nested deeper than 32 levels"):
        load_table(path)


# ----------------------------------------------------------------------------- layouts
@pytest.mark.parametrize(
    ("joints", "message"),
    [
        (f"index_mcp = {{ value = {HUGE} }}", r"joints.index_mcp.value'.*401 digits"),
        (f"index_mcp = {{ column = 'a', scale = {DIGITS} }}", r"not a valid TOML layout"),
        ("index_mcp = { column = 'a', offset = -inf }", r"joints.index_mcp.offset': -inf is not"),
        ("index_mcp = { column = 'a', scale = 'x' }", r"'scale' must be a finite number"),
        ("index_mcp = { columns = 'a' }", r"columns must be one or more column names"),
    ],
)
def test_layout_numbers_are_bounded(tmp_path: Path, joints: str, message: str) -> None:
    path = write(tmp_path, "l.toml", LAYOUT + "[joints]\n" + joints + "\n")
    with pytest.raises(LayoutError, match=message) as caught:
        load_layout(path)
    short(caught.value)


def test_layout_sizes_are_bounded(tmp_path: Path) -> None:
    columns = ", ".join(f'"c{k}"' for k in range(5000))
    path = write(tmp_path, "l.toml", LAYOUT.replace('["a"]', f"[{columns}]") + "[joints]\n")
    with pytest.raises(LayoutError, match=r"at most 1,024"):
        load_layout(path)
    path = write(tmp_path, "l.toml", LAYOUT.replace('"t"', "42") + "[joints]\n")
    with pytest.raises(LayoutError, match=r"field 'name' must be a string, got 42"):
        load_layout(path)


# ----------------------------------------------------------------------------- authors' XML
def test_xml_with_fifty_million_dimensions_is_refused_at_once(tmp_path: Path) -> None:
    path = write(tmp_path, "h.xml", '<hand Dimensions="50000000"><Curl_Dimension/></hand>')
    assert len(path.read_bytes()) <= 60
    start = time.perf_counter()
    with pytest.raises(XmlImportError, match=r"Dimensions=50000000>: at most 1024 joints") as e:
        import_xml(path, registry=tmp_path / "reg")
    assert time.perf_counter() - start < 2
    short(e.value)


@pytest.mark.parametrize(
    ("xml", "message"),
    [
        (f'<hand Dimensions="{DIGITS}"><Curl_Dimension/></hand>', r"got '9999.*5,000 characters"),
        (
            '<hand Dimensions="2"><Curl_Dimension><DimVals d0="1e400"/></Curl_Dimension></hand>',
            r"d0='1e400': not a finite number",
        ),
        (
            f'<hand Dimensions="2"><Curl_Dimension><DimVals d{DIGITS}="1"/></Curl_Dimension></hand>',
            r"attribute 'd999.*is not of the form dK",
        ),
        (
            f'<hand Name="{"n" * 100_000}" Dimensions="1"><Curl_Dimension/></hand>',
            r"a hand name may have at most 128 characters",
        ),
        (
            '<hand Dimensions="1"><Joint_Names><DimVals d0="' + "j" * 1000 + '"/></Joint_Names>'
            "<Curl_Dimension/></hand>",
            r"a joint name may have at most 128",
        ),
        ("<" + "a" * 100_000 + ">", r"not valid XML"),
    ],
)
def test_xml_values_are_bounded(tmp_path: Path, xml: str, message: str) -> None:
    path = write(tmp_path, "h.xml", xml)
    with pytest.raises(XmlImportError, match=message) as caught:
        parse_xml(path)
    short(caught.value)


def test_xml_missing_limits_list_is_short(tmp_path: Path) -> None:
    path = write(tmp_path, "h.xml", '<hand Dimensions="1000"><Curl_Dimension/></hand>')
    with pytest.raises(XmlImportError, match=r"miss joints \[0, 1, .*\(1000 in all\)") as e:
        import_xml(path, registry=tmp_path / "reg")
    short(e.value)


# ----------------------------------------------------------------------------- registry folders
def test_a_registry_folder_given_for_lookup_must_exist(tmp_path: Path) -> None:
    missing = tmp_path / "nothere"
    for call in (
        lambda: retarget.load_hand("human", registry=missing),
        lambda: list_hands(missing),
        lambda: registry_folders([tmp_path, missing]),
        lambda: find_descriptor("sdh8", missing),
    ):
        with pytest.raises(
            UnknownHandError, match=r"registry folders that do not exist: .*nothere"
        ):
            call()
    assert registry_folders(missing, allow_missing=True)[0] == missing


def test_adding_may_still_create_the_registry_folder(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "h.xml",
        '<hand Name="one" Dimensions="1"><Curl_Dimension><DimVals d0="1"/></Curl_Dimension>'
        '<Joint_Maxima><DimVals d0="1"/></Joint_Maxima><Joint_Minima><DimVals d0="0"/>'
        "</Joint_Minima></hand>",
    )
    new = tmp_path / "new" / "reg"
    assert import_xml(path, registry=new) == new / "one.toml"
    assert retarget.load_hand("one", registry=new).joint_names == ("j0",)
    mirrored = retarget.add_mirror("sdh8_mirror", "sdh8", registry=tmp_path / "other")
    assert mirrored.parent == tmp_path / "other"


def test_a_registry_path_that_is_a_file_is_still_named(tmp_path: Path) -> None:
    path = write(tmp_path, "file", "")
    with pytest.raises(RegistryError, match=r"--registry .*file: is a file"):
        retarget.load_hand("human", registry=path)


# ----------------------------------------------------------------------------- long paths
LONG = "x" * 5000


@pytest.mark.parametrize(
    "call",
    [
        lambda: load_descriptor(Path(LONG + ".toml")),
        lambda: load_table(LONG + ".toml"),
        lambda: load_layout(LONG + ".toml"),
        lambda: load_layout(LONG),
        lambda: import_xml(LONG + ".xml"),
        lambda: import_xml("h.xml", urdf=LONG + ".urdf"),
        lambda: retarget.load_hand("human", registry=LONG),
        lambda: retarget.load_hand(LONG),
        lambda: retarget.mapping("human", "sdh8", calibration=LONG + ".json"),
        lambda: retarget.mapping("human", "sdh8", method="joint", table=LONG + ".toml"),
        lambda: retarget.add_robot(LONG + ".urdf", "abc"),
        lambda: retarget.add_robot(robots_dir() / "sdh8.toml", "abc", registry=LONG),
    ],
)
def test_too_long_paths_in_the_python_api_are_one_short_error(
    call: Callable[[], object], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "h.xml").write_text('<hand Dimensions="1"><Curl_Dimension/></hand>')
    with pytest.raises(RetargetError) as caught:
        call()
    text = short(caught.value)
    assert "characters" in text  # the path (or name) is shortened, with its length


def test_a_descriptor_written_back_reads_the_same(tmp_path: Path) -> None:
    """Found by the fuzzer: a newline, DEL or a non-ASCII key did not survive descriptor_to_toml."""
    (tmp_path / "sdh8_calibration_poses.csv").write_bytes(
        (robots_dir() / "sdh8_calibration_poses.csv").read_bytes()
    )
    text = SDH8.replace('description = "', 'description = "two\\nlines \\u007f \\\\ \\" ', 1)
    text = text.replace("[joints]", '[joints]\n"é" = "none"\n"a.b" = "none"', 1)
    descriptor = load_descriptor(write(tmp_path, "sdh8.toml", text))
    again = parse_descriptor(
        tomllib.loads(descriptor_to_toml(descriptor)), source=descriptor.source
    )
    assert again == descriptor and "\n" in again.description


def test_layout_column_names_with_newlines_are_quoted(tmp_path: Path) -> None:
    """Found by the fuzzer: a column name with a newline went raw into the list of columns."""
    text = LAYOUT.replace('["a"]', '["a\\nb", "c"]') + "[joints]\nindex_mcp = { column = 'x' }\n"
    with pytest.raises(LayoutError, match=r"columns: 'a\\nb', c") as caught:
        load_layout(write(tmp_path, "l.toml", text))
    short(caught.value)
