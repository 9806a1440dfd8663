"""Same seeds, same rows: inline, local processes and Ray (a local instance) agree."""

from __future__ import annotations

import csv
import math

import pytest

from hrc_ompl.campaign.runner import WALL_CLOCK_COLUMNS, TrialSpec, run_campaign

KIN = {"plant": "kinematic", "latency": "fixed"}


def _rows(folder):
    with open(folder / "trials.csv", newline="") as fh:
        return {r["trial_id"]: r for r in csv.DictReader(fh)}


def _same(a: str, b: str) -> bool:
    if a == b:
        return True
    try:
        x, y = float(a), float(b)
    except ValueError:
        return False
    return math.isnan(x) and math.isnan(y)


def _specs(near_scene, far_scene):
    return [
        TrialSpec(near_scene, "constant_velocity", 0, **KIN),
        TrialSpec(far_scene, "ssm", 1, fault="dropout", **KIN),
    ]


def _assert_identical(a: dict, b: dict, specs) -> None:
    assert set(a) == set(b) == {s.trial_id for s in specs}
    for tid in a:
        assert a[tid]["status"] == "ok", a[tid]["error"]
        diff = {
            k: (a[tid][k], b[tid][k])
            for k in a[tid]
            if k not in WALL_CLOCK_COLUMNS and not _same(a[tid][k], b[tid][k])
        }
        assert not diff, (tid, diff)
    assert int(a[specs[0].trial_id]["replans"]) > 0  # the comparison covers planning too


def test_local_processes_and_inline_give_identical_rows(tmp_path, near_scene, far_scene):
    specs = _specs(near_scene, far_scene)
    run_campaign(specs, tmp_path / "inline", backend="inline", progress=False)
    run_campaign(specs, tmp_path / "proc", backend="process", workers=1, progress=False)
    _assert_identical(_rows(tmp_path / "inline"), _rows(tmp_path / "proc"), specs)


@pytest.mark.slow
def test_ray_and_local_processes_give_identical_rows(tmp_path, near_scene, far_scene):
    pytest.importorskip(
        "ray", reason="Ray is an optional extra (pip install 'hrc-ompl[ray]'); not installed"
    )
    specs = _specs(near_scene, far_scene)
    run_campaign(specs, tmp_path / "local", backend="process", workers=1, progress=False)
    stats = run_campaign(specs, tmp_path / "ray", backend="ray", workers=1, progress=False)
    assert stats["ran"] == 2
    assert stats["errors"] == 0
    _assert_identical(_rows(tmp_path / "local"), _rows(tmp_path / "ray"), specs)
