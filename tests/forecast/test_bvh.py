"""BVH loader: parsing, FK, rotation orders, name mapping, units, errors, real clips."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hrc_ompl.errors import ModelFileError
from hrc_ompl.forecast.bvh import (
    forward_kinematics,
    load_bvh,
    parse_bvh,
    skeleton_mapping,
    split_name,
)
from hrc_ompl.human import JOINT_INDEX as J
from hrc_ompl.human import bone_lengths

CMU_NAMES = {
    "hips": "Hips", "lhip": "LeftUpLeg", "lknee": "LeftLeg", "lankle": "LeftFoot",
    "rhip": "RightUpLeg", "rknee": "RightLeg", "rankle": "RightFoot", "spine": "Spine",
    "chest": "Spine1", "neck": "Neck", "head": "Head", "lclav": "LeftShoulder",
    "lsho": "LeftArm", "lelb": "LeftForeArm", "lwri": "LeftHand", "rclav": "RightShoulder",
    "rsho": "RightArm", "relb": "RightForeArm", "rwri": "RightHand",
}  # fmt: skip
CC_NAMES = {k: "CC_Base_" + v for k, v in {
    "hips": "Hip", "lhip": "L_Thigh", "lknee": "L_Calf", "lankle": "L_Foot", "rhip": "R_Thigh",
    "rknee": "R_Calf", "rankle": "R_Foot", "spine": "Spine01", "chest": "Spine02",
    "neck": "NeckTwist01", "head": "Head", "lclav": "L_Clavicle", "lsho": "L_Upperarm",
    "lelb": "L_Forearm", "lwri": "L_Hand", "rclav": "R_Clavicle", "rsho": "R_Upperarm",
    "relb": "R_Forearm", "rwri": "R_Hand"}.items()}  # fmt: skip
MIXAMO_NAMES = {k: "mixamorig:" + v for k, v in CMU_NAMES.items()}
GENERIC_NAMES = {
    "hips": "pelvis", "lhip": "l_hip", "lknee": "l_knee", "lankle": "l_ankle", "rhip": "r_hip",
    "rknee": "r_knee", "rankle": "r_ankle", "spine": "spine", "chest": "chest", "neck": "neck",
    "head": "head", "lclav": "l_clavicle", "lsho": "l_shoulder", "lelb": "l_elbow",
    "lwri": "l_wrist", "rclav": "r_clavicle", "rsho": "r_shoulder", "relb": "r_elbow",
    "rwri": "r_wrist",
}  # fmt: skip


def tiny_bvh(
    n: dict, order: str = "Zrotation Xrotation Yrotation", frames: str | None = None
) -> str:
    """A 185 cm Y-up person in T-pose (cm). Frame 1 moves the root +10 cm in Z and
    turns the left forearm 90 deg about Z (the left hand then points up)."""
    ch3 = f"CHANNELS 3 {order}"

    def arm(s, x):
        return f"""JOINT {n[s + "clav"]} {{ OFFSET {3 * x} 12 0 {ch3}
      JOINT {n[s + "sho"]} {{ OFFSET {15 * x} 0 0 {ch3}
        JOINT {n[s + "elb"]} {{ OFFSET {28 * x} 0 0 {ch3}
          JOINT {n[s + "wri"]} {{ OFFSET {25 * x} 0 0 {ch3}
            End Site {{ OFFSET {8 * x} 0 0 }} }} }} }} }}"""

    def leg(s, x):
        return f"""JOINT {n[s + "hip"]} {{ OFFSET {10 * x} -5 0 {ch3}
    JOINT {n[s + "knee"]} {{ OFFSET 0 -45 0 {ch3}
      JOINT {n[s + "ankle"]} {{ OFFSET 0 -45 0 {ch3}
        End Site {{ OFFSET 0 -5 12 }} }} }} }}"""

    zeros = " ".join(["0"] * (6 + 3 * 18))
    if frames is None:
        f1 = ["0"] * (6 + 3 * 18)
        f1[1], f1[2] = "100", "10"
        lelb = 6 + 3 * 12  # channels of the left forearm: 12 joints precede it after the root
        f1[lelb + order.split().index("Zrotation")] = "90"
        frames = f"0 100 0 {zeros[6:]}\n" + " ".join(f1)
    text = f"""HIERARCHY
ROOT {n["hips"]}
{{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition {order}
  {leg("l", 1)}
  {leg("r", -1)}
  JOINT {n["spine"]} {{ OFFSET 0 10 0 {ch3}
    JOINT {n["chest"]} {{ OFFSET 0 30 0 {ch3}
      JOINT {n["neck"]} {{ OFFSET 0 15 0 {ch3}
        JOINT {n["head"]} {{ OFFSET 0 10 0 {ch3}
          End Site {{ OFFSET 0 20 0 }} }} }}
      {arm("l", 1)}
      {arm("r", -1)}
    }}
  }}
}}
MOTION
Frames: 2
Frame Time: 0.1
{frames}
"""
    # one token per line keeps the parser honest about braces on their own lines
    # one statement per line; "JOINT name {" and "} }" stay on one line (both occur in the wild)
    for kw in ("OFFSET", "CHANNELS", "JOINT", "End Site"):
        text = text.replace(" " + kw, "\n" + kw)
    return text


def write(tmp_path: Path, text: str, name: str = "tiny.bvh") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_fk_and_mapping_give_known_positions(tmp_path):
    path = write(tmp_path, tiny_bvh(CMU_NAMES))
    bvh = parse_bvh(path)
    assert bvh.n_frames == 2
    assert len(bvh.joints) == 19 + 5
    pos, _ = forward_kinematics(bvh)
    lhand = bvh.index("LeftHand")
    np.testing.assert_allclose(pos[0, lhand], [71, 152, 0], atol=1e-9)
    np.testing.assert_allclose(pos[1, lhand], [46, 177, 10], atol=1e-9)
    clip = load_bvh(path, rate_hz=None, drop_tpose=False)
    assert clip.meta["unit"] == "cm"
    assert clip.meta["up_axis"] == "+Y"
    assert clip.meta["height_m"] == pytest.approx(1.85)
    p = clip.positions  # metres, Z up: (x, y, z) -> (x, -z, y); floor at the ankles (5 cm)
    np.testing.assert_allclose(p[0, J["LWPS"]], [0.71, 0.0, 1.47], atol=1e-9)
    np.testing.assert_allclose(p[1, J["LWPS"]], [0.46, -0.10, 1.72], atol=1e-9)
    np.testing.assert_allclose(p[1, J["LAEL"]], [0.46, -0.10, 1.47], atol=1e-9)
    np.testing.assert_allclose(p[0, J["RKNE"]], [-0.10, 0.0, 0.45], atol=1e-9)
    np.testing.assert_allclose(p[0, J["LHEE"]], [0.10, 0.0, 0.0], atol=1e-9)
    # L3 on the spine at 34 % of the hip-to-shoulder height, C7 above the shoulders
    assert p[0, J["RHIP"], 2] < p[0, J["L3"], 2] < p[0, J["C7"], 2]
    assert p[0, J["C7"], 2] > p[0, J["LSHO"], 2]
    # the person faces +Z in the file, i.e. -Y after Y-up -> Z-up: CLAV is in front of C7
    assert p[0, J["CLAV"], 1] < p[0, J["C7"], 1]


@pytest.mark.parametrize(
    "names",
    [CMU_NAMES, CC_NAMES, MIXAMO_NAMES, GENERIC_NAMES],
    ids=["cmu", "reallusion", "mixamo", "generic"],
)
def test_naming_conventions_map_to_the_same_skeleton(tmp_path, names):
    ref = load_bvh(write(tmp_path, tiny_bvh(CMU_NAMES), "ref.bvh"), rate_hz=None, drop_tpose=False)
    clip = load_bvh(write(tmp_path, tiny_bvh(names)), rate_hz=None, drop_tpose=False)
    np.testing.assert_allclose(clip.positions, ref.positions, atol=1e-9)


@pytest.mark.parametrize(
    "order", ["Xrotation Yrotation Zrotation", "Yrotation Zrotation Xrotation"]
)
def test_rotation_order_is_applied_as_listed(tmp_path, order):
    text = f"""HIERARCHY
ROOT a
{{
OFFSET 0 0 0
CHANNELS 3 {order}
End Site
{{
OFFSET 1 2 3
}}
}}
MOTION
Frames: 1
Frame Time: 0.01
30 -50 70
"""
    bvh = parse_bvh(write(tmp_path, text))
    pos, rot = forward_kinematics(bvh)

    def R(axis, deg):
        a = np.deg2rad(deg)
        c, s = np.cos(a), np.sin(a)
        return {"X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
                "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
                "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]  # fmt: skip

    axes = [c[0] for c in order.split()]
    M = R(axes[0], 30) @ R(axes[1], -50) @ R(axes[2], 70)
    np.testing.assert_allclose(rot[0, 0], M, atol=1e-12)
    np.testing.assert_allclose(pos[0, 1], M @ [1, 2, 3], atol=1e-12)


def test_split_name_handles_common_schemes():
    assert split_name("mixamorig:LeftForeArm") == ("L", "forearm")
    assert split_name("CC_Base_R_Thigh") == ("R", "thigh")
    assert split_name("LowerBack") == ("", "lowerback")
    assert split_name("LHipJoint") == ("L", "hipjoint")
    assert split_name("hand_r") == ("R", "hand")
    assert split_name("Bip01 L Hand") == ("L", "hand")


def test_corrupt_file_error_names_file_and_line(tmp_path):
    good = tiny_bvh(CMU_NAMES)
    lines = good.splitlines()
    lines[-1] = " ".join(lines[-1].split()[:-3])  # last frame misses three values
    path = write(tmp_path, "\n".join(lines) + "\n", "broken.bvh")
    with pytest.raises(ModelFileError, match=rf"broken\.bvh:{len(lines)}: motion line has"):
        parse_bvh(path)
    bad_offset = good.replace("OFFSET 0 -45 0", "OFFSET 0 -45", 1)
    line = next(i for i, s in enumerate(bad_offset.splitlines(), 1) if s.strip() == "OFFSET 0 -45")
    with pytest.raises(ModelFileError, match=rf"offset\.bvh:{line}: OFFSET needs 3 numbers"):
        parse_bvh(write(tmp_path, bad_offset, "offset.bvh"))
    with pytest.raises(ModelFileError, match=r"words\.bvh:1: expected 'HIERARCHY'"):
        parse_bvh(write(tmp_path, "hello\n", "words.bvh"))


def test_missing_limbs_are_reported(tmp_path):
    names = dict(CMU_NAMES, lwri="LeftPaw")
    with pytest.raises(ModelFileError, match="L hand/wrist"):
        skeleton_mapping(parse_bvh(write(tmp_path, tiny_bvh(names))))


@pytest.mark.mocap
def test_shared_clips_have_rigid_bones_and_plausible_height(mocap_dir):
    files = sorted(mocap_dir.glob("*.bvh"))
    assert files
    conventions = set()
    for f in files:
        clip = load_bvh(f)
        assert clip.rate_hz == 10.0
        p = clip.positions
        assert np.all(np.isfinite(p))
        bl = bone_lengths(p)
        sd = bl.std(axis=0)
        # limbs are rigid segments of the BVH: constant to < 1 mm; spine/pelvis bones
        # span real spine joints and may vary a few mm
        limbs = [4, 5, 6, 7, 10, 11, 12, 13]
        assert sd[limbs].max() < 1e-3, (f.name, sd)
        assert sd.max() < 8e-3, (f.name, sd)
        assert 1.4 <= clip.meta["height_m"] <= 2.0, (f.name, clip.meta["height_m"])
        z = np.median(p[..., 2], axis=0)
        assert z[J["C7"]] > z[J["L3"]] > z[J["LKNE"]] > z[J["LHEE"]]
        conventions.add(clip.meta["unit"])
    assert {"cm", "cmu_asf"} <= conventions
