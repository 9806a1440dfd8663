"""Scenario definitions as data: file round trips, validation errors, seeded draws, BVH clips."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hrc_ompl.campaign.params import Choice, Uniform, draw, parse_param
from hrc_ompl.campaign.scenarios import (
    BvhMotion,
    ScenarioSpec,
    ScriptMotion,
    StandMotion,
    builtin_scenarios,
    dump_scenario,
    load_scenario,
    resolve_scenarios,
    scenario_from_dict,
    scenario_to_dict,
)
from hrc_ompl.errors import InputError
from hrc_ompl.execution.sensing import Dropout
from hrc_ompl.human import ROOT

REPO = Path(__file__).resolve().parents[2]


def _script() -> ScenarioSpec:
    motion = ScriptMotion(
        start_m=(2.0, Uniform(-1.0, 1.0)),
        heading_rad=math.pi,
        steps=(
            {"action": "stand", "duration_s": Uniform(0.2, 0.6)},
            {"action": "walk_to", "target_m": (1.3, 0.0), "speed_mps": 1.0},
            {"action": "reach", "target_m": (0.8, 0.0, 0.7), "hand": Choice(("left", "right"))},
            {"action": "stand", "duration_s": 1.0},
        ),
        height_m=Uniform(1.6, 1.9),
    )
    return ScenarioSpec(
        name="custom", motion=motion, start_delay_s=Uniform(0.0, 1.0), faults=(Dropout(1.0, 0.3),)
    )


@pytest.mark.parametrize("suffix", [".toml", ".json"])
def test_every_builtin_and_a_script_round_trip(tmp_path, suffix):
    specs = [*builtin_scenarios().values(), _script()]
    for spec in specs:
        path = dump_scenario(spec, tmp_path / f"{spec.name}{suffix}")
        back = load_scenario(path)
        assert back == spec, spec.name
        assert back.digest() == spec.digest()
        a, b = spec.instance(4), back.instance(4)
        assert np.array_equal(a.clip.positions, b.clip.positions)
        assert a.person_start_s == b.person_start_s


def test_example_files_match_the_builtins():
    files = sorted((REPO / "scenarios").glob("S*.toml"))
    assert [f.stem for f in files] == ["S1", "S2", "S3", "S4"]
    builtins = builtin_scenarios()
    for f in files:
        assert load_scenario(f) == builtins[f.stem], f"{f} is out of date (--write-scenarios)"


def test_example_script_and_bvh_files_load():
    for name in ("walk_then_reach.toml", "bvh_walk.toml"):
        spec = load_scenario(REPO / "scenarios" / name)
        assert spec.name
        assert spec.motion.kind in ("script", "bvh")


def test_seed_fixes_the_person_and_seeds_differ():
    s2 = builtin_scenarios()["S2"]
    a, b, c = s2.instance(0), s2.instance(0), s2.instance(1)
    assert np.array_equal(a.clip.positions, b.clip.positions)
    assert a.params == b.params
    assert not np.array_equal(a.clip.positions[:5], c.clip.positions[:5]) or a.params != c.params
    # every random field is recorded, and the drawn values are inside their ranges
    assert set(a.params) >= {
        "start_delay_s",
        "motion.speed_mps",
        "motion.height_m",
        "motion.reverse",
        "motion.offset_m",
    }
    assert 0.8 <= a.params["motion.speed_mps"] <= 1.6
    assert 1.1 <= a.params["motion.offset_m"][0] <= 1.4
    # the walk goes across the workspace: the root's y covers the cell in front of the robot
    root = a.clip.positions[:, ROOT]
    assert root[:, 1].min() < -2.0
    assert root[:, 1].max() > 2.0
    assert np.allclose(root[:, 0], a.params["motion.offset_m"][0], atol=0.1)
    # height: the head-ish joints sit near the drawn height
    assert abs(a.clip.positions[0, :, 2].max() - 0.86 * a.params["motion.height_m"]) < 0.15


def test_s3_sees_the_person_through_the_synthetic_camera_with_missing_joints():
    inst = builtin_scenarios()["S3"].instance(2)
    est = inst.estimator()
    assert est is not None
    counts = []
    for k in range(0, inst.clip.n_frames, 3):
        _, mask = est(0.1 * k, inst.clip.positions[k])
        counts.append(int(mask.sum()))
    assert max(counts) >= 8  # the person is seen ...
    assert min(counts) < 15  # ... and joints go missing (occluder / self-occlusion)


def test_s1_stands_still_near_the_base():
    inst = builtin_scenarios()["S1"].instance(3)
    root = inst.clip.positions[:, ROOT, :2]
    assert np.max(np.linalg.norm(root - root[0], axis=1)) < 0.3
    assert 0.5 < np.linalg.norm(root[0]) < 1.3


def _base() -> dict:
    return scenario_to_dict(builtin_scenarios()["S2"])


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda d: d.update(colour="red"), r"unknown key\(s\) \['colour'\]"),
        (lambda d: d.pop("name"), "missing required key 'name'"),
        (lambda d: d.pop("motion"), r"missing required table \[motion\]"),
        (lambda d: d["motion"].update(kind="teleport"), "motion kind must be one of"),
        (lambda d: d["motion"].update(speed_mps={"uniform": [2.0, 1.0]}), "low <= high"),
        (lambda d: d["motion"].update(speed_mps={"gauss": [1.0, 0.1]}), "distribution table"),
        (lambda d: d["motion"].update(speed_mps=-1.0), "speed_mps must be > 0"),
        (lambda d: d["motion"].update(start_m=[1.0]), "start_m must be a list of 2 numbers"),
        (lambda d: d["motion"].update(height_m=3.0), r"height_m must be within"),
        (lambda d: d["motion"].update(wings=2), r"\[motion\].*unknown key"),
        (lambda d: d["task"].update(velocity_scale=2.0), r"\[task\].*velocity_scale"),
        (
            lambda d: d["perception"].update(
                occluders=[{"center_m": [1, 0, 1], "size_m": [1, 1, 1]}]
            ),
            "need a camera",
        ),
        (lambda d: d.update(faults=[{"type": "gremlin"}]), r"faults\[0\].*fault type"),
        (lambda d: d.update(format_version=7), "format_version 7"),
        (lambda d: d.update(t_max_s=0), "t_max_s must be > 0"),
        (lambda d: d.update(name="a/b"), "must not contain"),
    ],
)
def test_validation_errors_name_the_problem(mutate, match):
    d = _base()
    mutate(d)
    with pytest.raises(InputError, match=match):
        scenario_from_dict(d, source="my.toml")


def test_script_validation():
    with pytest.raises(InputError, match="action must be one of"):
        ScriptMotion(steps=({"action": "dance"},))
    with pytest.raises(InputError, match="unknown argument 'speed'"):
        ScriptMotion(steps=({"action": "walk_to", "target_m": (1, 1), "speed": 2},))
    with pytest.raises(InputError, match=r"needs \['target_m'\]"):
        ScriptMotion(steps=({"action": "reach"},))
    with pytest.raises(InputError, match="hand must be one of"):
        ScriptMotion(steps=({"action": "reach", "target_m": (1, 0, 1), "hand": "tail"},))
    with pytest.raises(InputError, match="at least one step"):
        ScriptMotion(steps=())


def test_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = 'x'\n[motion\n")
    with pytest.raises(InputError, match="bad.toml: not valid TOML"):
        load_scenario(bad)
    with pytest.raises(InputError, match="not found"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(InputError, match="neither a built-in"):
        resolve_scenarios(["S9"])
    folder = tmp_path / "more"
    folder.mkdir()
    (folder / "a.json").write_text(json.dumps(_base()))
    assert [s.name for s in resolve_scenarios([str(folder)])] == ["S2"]
    with pytest.raises(InputError, match="two scenarios are named 'S2'"):
        resolve_scenarios(["S2", str(folder)])


def test_params_draw_in_order_and_choice_of_vectors():
    p = parse_param([{"uniform": [0, 1]}, 2.0], "v")
    assert isinstance(p[0], Uniform)
    assert p[1] == 2.0
    rng1, rng2 = np.random.default_rng(5), np.random.default_rng(5)
    assert draw(p, rng1) == draw(p, rng2)
    c = parse_param({"choice": [[1, 2], [3, 4]]}, "c")
    assert isinstance(c, Choice)
    assert draw(c, np.random.default_rng(0)) in ((1, 2), (3, 4))
    st = StandMotion(position_m={"choice": [[1.0, 1.0], [1.0, -1.0]]})
    assert st.drawn(np.random.default_rng(0)).position_m in ((1.0, 1.0), (1.0, -1.0))


def test_bvh_motion_validation(tmp_path):
    with pytest.raises(InputError, match="needs a 'path'"):
        BvhMotion(path="")
    spec = ScenarioSpec(
        name="b", motion=BvhMotion(path="nope.bvh"), source=str(tmp_path / "x.toml")
    )
    with pytest.raises(InputError, match="not found"):
        spec.instance(0)


@pytest.mark.mocap
def test_bvh_clip_is_placed_turned_and_rescaled(mocap_dir, tmp_path):
    clip_path = sorted(mocap_dir.glob("*.bvh"))[0]
    motion = BvhMotion(
        path=str(clip_path), position_m=(1.5, -0.5), heading_rad=Uniform(0.5, 0.5), height_m=1.6
    )
    spec = ScenarioSpec(name="bvh", motion=motion)
    inst = spec.instance(0)
    p = inst.clip.positions
    assert p.shape[1:] == (15, 3)
    assert inst.clip.rate_hz == 10.0
    assert np.allclose(p[0, ROOT, :2], (1.5, -0.5), atol=1e-9)
    assert abs(np.max(p[0, :, 2]) - 0.86 * 1.6) < 0.15
    back = load_scenario(dump_scenario(spec, tmp_path / "bvh.toml"))
    assert back == replace(spec, source=back.source)
    assert np.array_equal(back.instance(0).clip.positions, p)
