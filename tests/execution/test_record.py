"""A trial's Rerun recording and PNG: written, read back with Rerun's reader, events counted."""

from __future__ import annotations

from hrc_ompl.execution.plots import plot_trial
from hrc_ompl.execution.record import log_trial
from hrc_ompl.human import HumanModel
from hrc_ompl.viz import (
    APF,
    EVENTS,
    FORECAST,
    HUMAN_OBSERVED,
    TREE,
    RunRecorder,
    read_recording,
)


def test_recording_and_plot_of_a_replanning_trial(world, tmp_path, detour_planner):
    planner = detour_planner(fail_first=1)
    monitor, log, res, _ = world.run(planner=planner, keep_frames=True)
    assert res.replans == 2
    path = tmp_path / "trial.rrd"
    with RunRecorder(path) as rec:
        log_trial(rec, monitor, log, robot=world.robot, human=HumanModel())
    summary = read_recording(path)
    # one tree per planner call that returned one (the first call fails without a tree)
    assert len(monitor.plan_trees) == planner.calls - 1
    assert all(edges.shape[1:] == (2, 6) for _, edges in monitor.plan_trees)
    for entity in (APF, EVENTS, HUMAN_OBSERVED, f"{FORECAST}/10", "metrics/clearance_m", TREE):
        assert entity in summary.entity_paths, summary.entity_paths
    assert summary.count_events("replan") == res.replans
    assert summary.count_events("commit") == res.replans_committed
    assert summary.count_events("hold") == res.holds + 1  # + the return to HOLD after the failure
    png = plot_trial(res, tmp_path / "trial.png")
    assert png.stat().st_size > 10_000
