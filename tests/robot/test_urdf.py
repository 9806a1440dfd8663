"""URDF file handling: locating the shipped file, parse errors that name file and element."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from hrc_ompl.errors import ModelFileError
from hrc_ompl.robot import UR16e, default_urdf_path
from hrc_ompl.robot.model import RobotModel
from hrc_ompl.robot.urdf import parse_urdf, physics_only_urdf_text


@pytest.fixture(scope="module")
def urdf_text() -> str:
    return default_urdf_path().read_text()


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "robot.urdf"
    p.write_text(text)
    return p


def test_default_path_is_repo_urdf():
    p = default_urdf_path()
    assert p.name == "ur16e.urdf"
    assert p.is_file()


def test_parse_shipped_file():
    m = parse_urdf(default_urdf_path())
    assert m.name == "ur16e"
    assert len(m.links) == 8
    assert len(m.joints) == 7
    kinds = [c.kind for link in m.links for c in link.collisions]
    assert kinds == ["capsule"] * 7
    assert [j.type for j in m.joints].count("revolute") == 6


def test_missing_file_names_the_file(tmp_path):
    missing = tmp_path / "nope.urdf"
    with pytest.raises(ModelFileError, match="nope.urdf"):
        UR16e(missing)


def test_not_xml_names_the_file(tmp_path, urdf_text):
    p = _write(tmp_path, urdf_text[: len(urdf_text) // 2])
    with pytest.raises(ModelFileError, match=r"robot\.urdf: not well-formed XML"):
        UR16e(p)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        # a joint origin with two numbers
        (
            '<origin xyz="-0.4784 0 0" rpy="0 0 0"/>',
            '<origin xyz="-0.4784 0" rpy="0 0 0"/>',
            r"<joint name='elbow_joint'> <origin>: origin xyz",
        ),
        # a non-numeric capsule radius
        (
            '<capsule radius="0.08"',
            '<capsule radius="wide"',
            r"<link name='upper_arm_link'> <collision #0> <capsule>: radius",
        ),
        # a negative radius
        (
            '<capsule radius="0.065"',
            '<capsule radius="-0.065"',
            r"<link name='forearm_link'> <collision #0> <capsule>: radius must be > 0",
        ),
        # a revolute joint without limits
        (
            '<limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" '
            'velocity="3.141592653589793"/>',
            "",
            r"<joint name='elbow_joint'>: a revolute joint needs a <limit> element",
        ),
        # an unsupported joint type
        (
            'name="wrist_3_joint" type="revolute"',
            'name="wrist_3_joint" type="floating"',
            r"<joint name='wrist_3_joint'>: type='floating' is not supported",
        ),
        # a joint pointing at a link that does not exist
        (
            '<child link="forearm_link"/>',
            '<child link="forearm"/>',
            r"<joint name='elbow_joint'> refers to unknown link 'forearm'",
        ),
        # an unknown geometry element
        (
            '<geometry><capsule radius="0.055" length="0.08"/></geometry>',
            '<geometry><blob radius="0.055"/></geometry>',
            r"<blob>: unknown geometry element",
        ),
    ],
)
def test_malformed_element_is_named(tmp_path, urdf_text, old, new, message):
    assert old in urdf_text
    p = _write(tmp_path, urdf_text.replace(old, new, 1))
    with pytest.raises(ModelFileError, match=message) as err:
        UR16e(p)
    assert str(p) in str(err.value)


def test_wrong_root_and_two_roots(tmp_path, urdf_text):
    p = _write(tmp_path, "<model><link name='a'/></model>")
    with pytest.raises(ModelFileError, match=r"root element is <model>"):
        parse_urdf(p)
    two = urdf_text.replace("</robot>", '<link name="floating_part"/></robot>')
    with pytest.raises(
        ModelFileError, match=r"expected one root link, found \['base_link', 'floating_part'\]"
    ):
        RobotModel(_write(tmp_path, two))


def test_general_axis_and_prismatic_match_numpy(tmp_path):
    """The fused kernel handles non-z axes and prismatic joints like the numpy reference."""
    text = """<robot name="toy">
      <link name="a"><collision><geometry><sphere radius="0.1"/></geometry></collision></link>
      <link name="b"><collision><origin xyz="0.1 0 0" rpy="0.3 0.2 0.1"/>
        <geometry><capsule radius="0.05" length="0.2"/></geometry></collision></link>
      <link name="c"><collision>
        <geometry><capsule radius="0.04" length="0.1"/></geometry></collision></link>
      <link name="tip"/>
      <joint name="j1" type="revolute"><parent link="a"/><child link="b"/>
        <origin xyz="0 0 0.3" rpy="0.1 -0.2 0.3"/><axis xyz="1 1 0"/>
        <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
      <joint name="j2" type="prismatic"><parent link="b"/><child link="c"/>
        <origin xyz="0.2 0 0"/><axis xyz="0 1 1"/>
        <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/></joint>
      <joint name="j3" type="continuous"><parent link="c"/><child link="tip"/>
        <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/></joint>
    </robot>"""
    p = _write(tmp_path, text)
    fast, ref = RobotModel(p), RobotModel(p, backend="numpy")
    assert fast.joint_names == ("j1", "j2", "j3")
    assert fast.tool_link == "tip"
    q = np.random.default_rng(0).uniform(-0.5, 0.5, size=(300, 3))
    for name in ("link_poses", "capsules", "tool_pose"):
        np.testing.assert_allclose(getattr(fast, name)(q), getattr(ref, name)(q), atol=1e-13)
    # rotations stay rotations
    R = fast.link_poses(q)[:, :, :3, :3]
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    # prismatic joint moves link c along its axis, in the joint frame
    q0 = np.zeros(3)
    q1 = np.array([0.0, 0.3, 0.0])
    d = fast.link_poses(q1)[0, 2, :3, 3] - fast.link_poses(q0)[0, 2, :3, 3]
    assert np.linalg.norm(d) == pytest.approx(0.3)


def test_physics_only_text_drops_visuals(urdf_text):
    text = physics_only_urdf_text(default_urdf_path())
    assert "<visual" in urdf_text
    assert "<visual" not in text
    assert len(re.findall("<collision>", text)) == 7
