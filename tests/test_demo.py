"""``hrc-ompl demo``: the walk-by trial ends without contact and with clearance above 250 mm."""

from __future__ import annotations

import json

import pytest

from hrc_ompl.cli.main import main

REQUIRED = ("contact", "min_clearance_m", "replans", "plan_latency_p95_s")


def run_demo(capsys, *args):
    code = main(["demo", "--json", *args])
    out = capsys.readouterr().out.strip().splitlines()
    return code, json.loads(out[-1])


def test_short_demo_trial_no_contact_and_clearance_above_250_mm(tmp_path, capsys):
    # The demo's walk-by on the ideal kinematic arm with the constant-velocity forecaster:
    # the same loop as the full demo, minus SAPIEN and torch (fast).
    code, m = run_demo(
        capsys,
        "--plant",
        "kinematic",
        "--method",
        "constant_velocity",
        "--no-rrd",
        "--out",
        str(tmp_path),
    )
    assert code == 0
    for key in REQUIRED:
        assert key in m
    assert m["contact"] is False
    assert m["min_clearance_m"] > 0.25
    assert m["replans"] >= 1
    assert m["completed"] is True
    assert (tmp_path / "demo.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["replans"] == m["replans"]
    assert saved["transitions"][0]["cause"] == "start"


@pytest.mark.slow
def test_full_demo_twin_shipped_forecaster_and_recording(tmp_path, capsys):
    from hrc_ompl.viz import read_recording

    code, m = run_demo(capsys, "--out", str(tmp_path))
    assert code == 0
    assert m["contact"] is False
    assert m["min_clearance_m"] > 0.25
    assert m["replans"] >= 1
    assert m["max_tracking_error_deg"] < 1.0
    assert m["total_wall_time_s"] < 60.0
    rec = read_recording(tmp_path / "demo.rrd")
    assert rec.count_events("replan") == m["replans"]
