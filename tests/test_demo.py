"""``hrc-ompl demo``: the person pauses in the arm's way and the arm replans around them.

The short demo trial runs the full demo's loop (shipped forecaster, A-RRT*,
the commit rule) on the ideal kinematic arm with fixed latencies, so it is
fast and exactly reproducible. It must commit an A-RRT* detour while the arm
carries the object from the pick to the place, go back to nominal motion
afterwards, and never come within 250 mm of the person.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import hrc_ompl.execution.trial as trial_module
from hrc_ompl.cli.demo import PICK_M, PLACE_M, demo_person
from hrc_ompl.cli.main import main
from hrc_ompl.execution import Cause, MonitorState
from hrc_ompl.execution.monitor import ExecutionMonitor

REQUIRED = ("contact", "min_clearance_m", "replans", "plan_latency_p95_s")
TRIGGERS = (Cause.RISK, Cause.CLEARANCE)
#: joint speed (rad/s) above which the arm counts as moving when a hold is triggered
MOVING_RAD_S = 0.05


class SpyMonitor(ExecutionMonitor):
    """The trial's monitor, kept for inspection, noting what the arm did at every hold."""

    instances: list[SpyMonitor] = []

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        #: (t, segment index, motion kind, max |qd| commanded (rad/s), cause) per hold
        self.hold_log: list[tuple[float, int, str, float, Cause]] = []
        SpyMonitor.instances.append(self)

    def _hold(self, t, a, cause, detail, *, replan):
        m = self._motion_at(t)
        qd = m.traj.sample(t - m.t_start)[1] if m.kind != "stop" else np.zeros(6)
        self.hold_log.append((t, self._segment, m.kind, float(np.max(np.abs(qd))), cause))
        super()._hold(t, a, cause, detail, replan=replan)


def run_demo(capsys, *args):
    code = main(["demo", "--json", *args])
    out = capsys.readouterr().out.strip().splitlines()
    return code, json.loads(out[-1])


def test_demo_person_stops_at_the_table_middle_then_walks_on():
    clip = demo_person(0, lane_x_m=1.15, pause_s=4.5)
    root = clip.positions[:, 8]
    assert np.allclose(root[:, 0], 1.15, atol=0.05)  # on the lane throughout
    at_middle = np.abs(root[:, 1]) < 0.02
    assert at_middle.sum() / clip.rate_hz >= 4.5  # stands there for the pause
    assert root[0, 1] > 2.0  # and crosses the whole way
    assert root[-1, 1] < -2.0
    # The pause is in the way of the transfer: between the pick (+y) and the place (-y).
    assert PLACE_M[1] < 0.0 < PICK_M[1]


def test_short_demo_trial_commits_a_detour_during_the_transfer(tmp_path, capsys, monkeypatch):
    SpyMonitor.instances = []
    monkeypatch.setattr(trial_module, "ExecutionMonitor", SpyMonitor)
    code, m = run_demo(
        capsys,
        "--plant",
        "kinematic",
        "--latency",
        "fixed",
        "--no-rrd",
        "--out",
        str(tmp_path),
    )
    assert code == 0
    for key in REQUIRED:
        assert key in m
    assert m["contact"] is False
    assert m["min_clearance_m"] >= 0.25, m["min_clearance_m"]
    assert m["completed"] is True
    assert m["object_placed"] is True
    # At least one A-RRT* plan reached the drives as a detour, and the arm went back to
    # nominal motion afterwards.
    assert m["replans_committed"] >= 1, m["replan_outcomes"]
    assert m["detours"], m["replan_outcomes"]
    assert all(d["back_to_nominal_s"] is not None for d in m["detours"]), m["detours"]
    # Every replan is accounted for: committed, or refused with the commit rule's reason.
    outcomes = m["replan_outcomes"]
    assert len(outcomes) == m["replans"]
    assert sum(o["committed"] for o in outcomes) == m["replans_committed"]
    assert all(o["committed"] or o["reason"] for o in outcomes)

    # The monitor's own record: a detour committed in the transfer leg (pick -> place),
    # replanned after a hold that the rescoring triggered while the arm was moving.
    (mon,) = SpyMonitor.instances
    names = [s.name for s in mon.segments]
    transfer = names.index("place")
    assert names[transfer - 1] == "pick"
    ends = mon.segment_end_times
    assert len(ends) == len(names)  # every leg finished
    start = ends[transfer - 1] + mon.segments[transfer].dwell_before_s  # the lift begins
    detours = [t for t, _, kind in mon.committed_paths if kind == "detour"]
    in_transfer = [t for t in detours if start < t < ends[transfer]]
    assert in_transfer, (detours, ends)
    t_commit = in_transfer[0]
    holds = [h for h in mon.hold_log if h[0] < t_commit]
    assert holds, mon.hold_log
    t_hold, seg, kind, speed, cause = holds[-1]
    assert seg == transfer, holds[-1]
    assert t_hold > start, (holds[-1], start)
    assert cause in TRIGGERS, cause
    assert kind == "nominal", holds[-1]
    assert speed > MOVING_RAD_S, holds[-1]
    committed = [tr for tr in mon.transitions if tr.cause is Cause.PLAN_COMMITTED]
    assert any(tr.t_s == pytest.approx(t_commit) for tr in committed)
    assert any(tr.dst is MonitorState.NOMINAL and tr.t_s > t_commit for tr in mon.transitions)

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
    assert m["min_clearance_m"] >= 0.25
    assert m["replans"] >= 1
    assert m["replans_committed"] >= 1
    assert m["detours"]
    assert m["max_tracking_error_deg"] < 1.0
    assert m["total_wall_time_s"] < 60.0
    rec = read_recording(tmp_path / "demo.rrd")
    assert rec.count_events("replan") == m["replans"]
