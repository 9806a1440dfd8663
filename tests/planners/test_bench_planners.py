"""``hrc-ompl bench planners``: fixed problem set and a one-problem smoke run."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from hrc_ompl.bench import planners as bench


@pytest.fixture(scope="module")
def problems():
    return bench.make_problems(3, seed=0)


def test_problems_are_fixed_and_blocked(problems):
    again = bench.make_problems(3, seed=0)
    assert [p.kind for p in problems] == ["static_base", "walk_by", "reach"]
    for a, b in zip(problems, again, strict=True):
        np.testing.assert_array_equal(a.start, b.start)
        np.testing.assert_array_equal(a.poses, b.poses)
        assert a.poses.shape == (bench.HORIZON + 1, 15, 3)


def test_smoke_run_writes_ompl_logs_and_json(tmp_path):
    parser = argparse.ArgumentParser()
    bench.add_arguments(parser)
    args = parser.parse_args(
        [
            "--problems",
            "1",
            "--runs",
            "1",
            "--time-limit",
            "0.5",
            "--out",
            str(tmp_path),
            "--planners",
            "ARRTstar,RRTConnect",
            "--seed",
            "1",
        ]  # fmt: skip
    )
    result = bench.run(args)
    for name in ("ARRTstar", "RRTConnect"):
        for key in ("success_rate", "time_p50_s", "time_p95_s", "path_length_mean"):
            assert key in result[name], f"{name}.{key}"
        assert "min_clearance_m" in result[name]
    assert json.loads(json.dumps(result))  # serialisable for --json
    logs = sorted(p.name for p in tmp_path.glob("*.log"))
    assert logs == ["p000_static_base_fast.log"]
    assert "OMPL version" in (tmp_path / logs[0]).read_text()
    rows = json.loads((tmp_path / "runs.json").read_text())
    assert {r["planner"] for r in rows} == {"ARRTstar", "RRTConnect"}
    table = bench.render(result)
    assert "| ARRTstar |" in table
    assert "time p50" in table
