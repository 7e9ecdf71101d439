"""Import the paper authors' XML hand-model format."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import retarget
from retarget.cli.main import main
from retarget.errors import DescriptorError, XmlImportError
from retarget.model.resources import urdf_dir
from retarget.model.xml_import import import_xml

# The paper authors' published 7-DOF Schunk SDH model file, in degrees.
SDH_XML = """<hand Name="Schunk SDH" Dimensions="7">
  <Spread_Dimension><DimVals d0="1"/></Spread_Dimension>
  <Size_Dimension><DimVals d1="-0.57735" d3="-0.57735" d5="-0.57735"/></Size_Dimension>
  <Curl_Dimension><DimVals d2="0.57735" d4="0.57735" d6="0.57735"/></Curl_Dimension>
  <Origin><DimVals d0="0" d1="5" d2="0" d3="5" d4="0" d5="5" d6="0"/></Origin>
  <Joint_Maxima><DimVals d0="90" d1="10" d2="90" d3="10" d4="90" d5="10" d6="90"/></Joint_Maxima>
  <Joint_Minima><DimVals d0="0" d1="-90" d2="0" d3="-90" d4="0" d5="-90" d6="0"/></Joint_Minima>
  <Joint_Names><DimVals d0="adduction" d1="f1_prox" d2="f1_dist" d3="fixed_prox" d4="fixed_dist" d5="f2_prox" d6="f2_dist"/></Joint_Names>
</hand>
"""


def test_descriptor_only_import_in_degrees(tmp_path: Path) -> None:
    xml = tmp_path / "sdh.xml"
    xml.write_text(SDH_XML)
    path = import_xml(xml, degrees=True, registry=tmp_path / "reg")
    hand = retarget.load_hand(path.stem, registry=tmp_path / "reg")
    assert hand.joint_names == (
        "adduction",
        "f1_prox",
        "f1_dist",
        "fixed_prox",
        "fixed_dist",
        "f2_prox",
        "f2_dist",
    )
    np.testing.assert_allclose(hand.upper, np.radians([90, 10, 90, 10, 90, 10, 90]))
    np.testing.assert_allclose(hand.origin, np.radians([0, 5, 0, 5, 0, 5, 0]))
    np.testing.assert_allclose(hand.projection[:, 1], [0, -1, 0, -1, 0, -1, 0] / np.sqrt(3))
    # the authors' delta: size extremes over the box with the origin counted in
    size_max = 3 * math.radians(95) / math.sqrt(3)
    size_min = -3 * math.radians(5) / math.sqrt(3)
    assert hand.delta[1] == pytest.approx(1 / (abs(size_max) + abs(size_min)))
    out = retarget.mapping("human", hand)(retarget.load_hand("human").origin)
    assert out.shape == (7,)


def test_import_with_a_urdf(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    xml = tmp_path / "sdh8.xml"
    xml.write_text("""<hand Name="sdh8 from xml" Dimensions="8">
      <Spread_Dimension><DimVals d2="1" d5="1"/></Spread_Dimension>
      <Size_Dimension><DimVals d0="-1" d3="-1" d6="-1"/></Size_Dimension>
      <Curl_Dimension><DimVals d1="1" d4="1" d7="1"/></Curl_Dimension>
      <Origin><DimVals/></Origin><Joint_Maxima><DimVals/></Joint_Maxima><Joint_Minima><DimVals/></Joint_Minima>
      <Joint_Names><DimVals/></Joint_Names></hand>""")
    code = main(
        [
            "import-xml",
            str(xml),
            "--urdf",
            str(urdf_dir() / "sdh8.urdf"),
            "--registry",
            str(tmp_path / "reg"),
        ]
    )
    assert code == 0, capsys.readouterr().err
    hand = retarget.load_hand("sdh8_from_xml", registry=tmp_path / "reg")
    np.testing.assert_allclose(hand.projection, retarget.load_hand("sdh8").projection)


@pytest.mark.parametrize(
    ("xml", "message"),
    [
        (
            "<hand Name='x' Dimensions='2'><Spread_Dimension><DimVals d0='1' d0x='2'/></Spread_Dimension></hand>",
            r"attribute 'd0x' is not of the form dK",
        ),
        (
            "<hand Name='x' Dimensions='2'><Spread_Dimension><DimVals d5='1'/></Spread_Dimension></hand>",
            r"joint index 5 is out of range for Dimensions=2 \(valid: 0..1\)",
        ),
        ("<hand Name='x' Dimensions='two'/>", r"Dimensions=...> must be the number of joints"),
        ("<robot/>", r"root element is <robot>, expected <hand>"),
        (
            "<hand Name='x' Dimensions='1'><Spread_Dimension><DimVals d0='1'/></Spread_Dimension>"
            "<Joint_Maxima><DimVals d0='90'/></Joint_Maxima>"
            "<Joint_Minima><DimVals d0='0'/></Joint_Minima></hand>",
            r"joint values reach 90, beyond 2 pi: .* these look like degrees: pass --degrees",
        ),
        (
            "<hand Name='x' Dimensions='2'><Spread_Dimension><DimVals d0='1'/></Spread_Dimension></hand>",
            r"without --urdf the limits come from Joint_Maxima / Joint_Minima, which miss joints \[0, 1\]",
        ),
        ("<hand", r"not valid XML"),
    ],
)
def test_malformed_xml(
    tmp_path: Path, xml: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.xml"
    path.write_text(xml)
    with pytest.raises(XmlImportError, match=message):
        import_xml(path, registry=tmp_path / "reg")
    assert main(["import-xml", str(path), "--registry", str(tmp_path / "reg")]) == 2
    assert "retarget import-xml: error:" in capsys.readouterr().err
    assert not list((tmp_path / "reg").glob("*.toml")) if (tmp_path / "reg").exists() else True


SHARED_XML = """<hand Name="shared" Dimensions="3">
  <Spread_Dimension><DimVals d0="0.8" d1="0.6"/></Spread_Dimension>
  <Size_Dimension><DimVals d0="-0.5" d2="-1"/></Size_Dimension>
  <Curl_Dimension><DimVals d2="1"/></Curl_Dimension>
  <Origin><DimVals d0="0" d1="-0.004" d2="0.2"/></Origin>
  <Joint_Maxima><DimVals d0="1" d1="1" d2="1.5"/></Joint_Maxima>
  <Joint_Minima><DimVals d0="-1" d1="0" d2="0"/></Joint_Minima>
</hand>
"""


def test_a_joint_on_several_axes_keeps_the_files_matrix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The file gives A itself: joint 0 weighs on spread and size, joint 2 on size and curl;
    each column is normalised as the tags' are, and the tag names the largest weight."""
    xml = tmp_path / "shared.xml"
    xml.write_text(SHARED_XML)
    registry = tmp_path / "reg"
    assert main(["import-xml", str(xml), "--registry", str(registry)]) == 0
    captured = capsys.readouterr()
    assert "A from the file" in captured.out
    # the origin 0.004 rad below its limit is moved onto it, with a warning naming the joint
    assert "origin of joint 'j1' (-0.004 rad) lies 0.004 rad outside its limits" in captured.err
    hand = retarget.load_hand("shared", registry)
    weights = np.array([[0.8, -0.5, 0.0], [0.6, 0.0, 0.0], [0.0, -1.0, 1.0]])
    np.testing.assert_allclose(hand.projection, weights / np.linalg.norm(weights, axis=0))
    assert hand.tags == ("spread", "spread", "-size")
    assert hand.origin[1] == 0.0
    out = retarget.mapping("human", hand)(retarget.load_hand("human").origin)
    assert out.shape == (3,) and np.all(np.isfinite(out))


def test_an_origin_far_outside_its_limits_is_still_an_error(tmp_path: Path) -> None:
    xml = tmp_path / "far.xml"
    xml.write_text(SHARED_XML.replace('d1="-0.004"', 'd1="-0.3"'))
    with pytest.raises(DescriptorError, match=r"origin.j1.*outside the joint limits"):
        import_xml(xml, registry=tmp_path / "reg")


def test_the_shipped_example_imports(tmp_path: Path) -> None:
    from retarget.io.bundled import data_dir

    example = data_dir() / "xml_hand_example.xml"
    path = import_xml(example, degrees=True, registry=tmp_path / "reg")
    hand = retarget.load_hand(path.stem, tmp_path / "reg")
    assert hand.n == 4 and hand.descriptor.projection
