"""The execution monitor's state machine on stand-ins (point robot, fake field and planner)."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.execution import (
    Cause,
    Dropout,
    ExecutionMonitor,
    FrozenStream,
    JointJump,
    LatencyModel,
    MonitorConfig,
    MonitorState,
    OutOfOrder,
    PlannerTimeout,
    RetryPolicy,
)
from hrc_ompl.forecast.base import Forecast


def causes(monitor, dst=None):
    return [tr.cause for tr in monitor.transitions if dst is None or tr.dst is dst]


def first_time(monitor, cause):
    return next(tr.t_s for tr in monitor.transitions if tr.cause is cause)


#: What a rescoring trigger is logged with: risk above tau, or clearance below the floor.
TRIGGERS = (Cause.RISK, Cause.CLEARANCE)


def first_trigger(monitor):
    return next(tr.t_s for tr in monitor.transitions if tr.cause in TRIGGERS)


def moved_between(log, t0, t1):
    sel = (log.t_s >= t0) & (log.t_s <= t1)
    q = log.q[sel]
    return float(np.abs(q - q[0]).max()) if len(q) else 0.0


def test_person_in_path_triggers_replan_before_contact(world):
    monitor, log, res, _ = world.run(person_xy=(0.0, 0.0))
    assert res.completed, monitor.transitions
    assert not res.contact
    assert res.replans >= 1
    assert res.replans_committed >= 1
    t_trigger = first_trigger(monitor)
    # The trigger came while the arm was still well away from the person.
    i = int(np.searchsorted(log.t_s, t_trigger))
    assert log.clearance_m[i] > 0.3, log.clearance_m[i]
    assert res.min_clearance_m > 0.2
    # NOMINAL -> HOLD -> REPLAN -> ... -> AVOID -> DONE, each with its cause.
    states = [tr.dst for tr in monitor.transitions]
    assert states[1:3] == [MonitorState.HOLD, MonitorState.REPLAN]
    assert causes(monitor)[1] in TRIGGERS
    assert causes(monitor)[2] is Cause.REPLAN_STARTED
    i_avoid = states.index(MonitorState.AVOID)
    assert monitor.transitions[i_avoid].cause is Cause.PLAN_COMMITTED
    assert states[-1] is MonitorState.DONE
    assert monitor.state is MonitorState.DONE


def test_without_a_person_the_task_runs_nominal(world):
    monitor, log, res, planner = world.run(person=False)
    assert res.completed
    assert res.replans == 0
    assert planner.calls == 0
    assert res.holds == 0
    assert res.task_time_s == pytest.approx(res.nominal_task_time_s, abs=0.02)
    assert np.isinf(res.min_clearance_m)


def test_far_person_causes_no_replan(world):
    monitor, log, res, planner = world.run(person_xy=(3.0, 0.0))
    assert res.completed
    assert res.replans == 0
    assert res.holds == 0


def test_stale_perception_holds_the_arm(world):
    # Person far away (no risk); perception drops out from 1.0 s to 3.0 s.
    monitor, log, res, _ = world.run(person_xy=(3.0, 0.0), faults=(Dropout(1.0, 2.0),))
    t_hold = first_time(monitor, Cause.STALE_PERCEPTION)
    # The last frame before the dropout was captured at 0.965 s: stale past 1.265 s.
    assert 1.26 <= t_hold <= 1.45
    stop_s = 0.6  # 0.5 rad/s at 1 rad/s^2, with margin
    assert moved_between(log, t_hold + stop_s, 3.0) == 0.0
    # Fresh frames again -> resumes after the hysteresis, completes.
    assert res.completed
    assert not res.contact
    assert any(f.cause is Cause.STALE_PERCEPTION and not f.active for f in monitor.faults)


def test_stale_perception_during_replan_blocks_commit(world):
    # Dropout right when the arm approaches the person: it must hold, never move into risk.
    monitor, log, res, _ = world.run(person_xy=(0.0, 0.0), faults=(Dropout(1.0, 3.0),))
    assert not res.contact
    assert Cause.STALE_PERCEPTION in causes(monitor)
    assert res.completed


class NanAfter:
    """A forecaster that breaks (NaN) after ``n`` calls; a stand-in for a faulty model."""

    name, horizon = "nan_after", 10

    def __init__(self, n):
        self.n, self.calls = n, 0

    def predict(self, history, mask=None):
        self.calls += 1
        last = np.nan_to_num(history[-1])
        mean = np.repeat(last[None], 10, axis=0)
        if self.calls > self.n:
            mean = mean.copy()
            mean[3, 2] = np.nan
            # What a careless model returns; Forecast itself would refuse it.
            return type("F", (), {"mean": mean, "spread": None})()
        return Forecast(mean=mean)

    def predict_batch(self, histories, masks=None):
        return [self.predict(h) for h in histories]


def test_nan_forecast_holds(world):
    cfg = MonitorConfig(predictor="constant_velocity")
    monitor, log, res, _ = world.run(
        person_xy=(3.0, 0.0), predictor=NanAfter(10), config=cfg, t_max_s=4.0
    )
    t_hold = first_time(monitor, Cause.INVALID_FORECAST)
    assert t_hold == pytest.approx(1.0, abs=0.05)
    assert moved_between(log, t_hold + 0.6, 4.0) == 0.0
    assert not res.completed
    assert monitor.state is MonitorState.HOLD


class Raising(NanAfter):
    def predict(self, history, mask=None):
        raise RuntimeError("model exploded")


def test_predictor_exception_holds(world):
    monitor, log, res, _ = world.run(person_xy=(3.0, 0.0), predictor=Raising(0), t_max_s=2.0)
    assert causes(monitor, MonitorState.HOLD)[0] is Cause.INVALID_FORECAST
    assert "model exploded" in monitor.faults[0].detail


def test_planner_failure_holds_and_retries(world, detour_planner):
    planner = detour_planner(fail_first=2)
    monitor, log, res, _ = world.run(person_xy=(0.0, 0.0), planner=planner)
    recs = monitor.replans
    assert [r.committed for r in recs[:3]] == [False, False, True]
    assert causes(monitor).count(Cause.PLANNER_TIMEOUT) == 2
    # Held still between the first trigger and the commit.
    t_trigger = recs[0].t_trigger_s
    assert moved_between(log, t_trigger + 0.6, recs[2].t_trigger_s) == 0.0
    # Retries waited for the backoff.
    assert recs[1].t_trigger_s - recs[0].t_ready_s >= RetryPolicy().backoff_s - 1e-9
    assert res.completed
    assert not res.contact
    assert res.replan_failures == 2


def test_injected_planner_timeout_charges_the_time_limit(world):
    cfg = MonitorConfig(predictor="constant_velocity", planner_time_limit_s=0.5)
    monitor, log, res, _ = world.run(
        person_xy=(0.0, 0.0), config=cfg, faults=(PlannerTimeout(0.0, 2.5),)
    )
    failed = [r for r in monitor.replans if not r.committed]
    assert failed
    assert all(r.plan_latency_s >= 0.5 for r in failed)
    assert res.completed
    assert not res.contact


def test_frozen_stream_holds(world):
    monitor, log, res, _ = world.run(
        person_xy=(3.0, 0.0), faults=(FrozenStream(1.0, 1.5),), t_max_s=20.0
    )
    t = first_time(monitor, Cause.FROZEN_PERCEPTION)
    assert 1.2 <= t <= 1.5
    assert res.completed


def test_jump_holds_then_recovers(world):
    monitor, log, res, _ = world.run(
        person_xy=(3.0, 0.0), faults=(JointJump(1.0, 0.5, offset_m=(0.0, 1.5, 0.0)),)
    )
    assert Cause.IMPLAUSIBLE_JUMP in causes(monitor, MonitorState.HOLD)
    assert res.completed


def test_out_of_order_frames_are_refused(world):
    monitor, log, res, _ = world.run(person_xy=(3.0, 0.0), faults=(OutOfOrder(1.0, 1.0),))
    assert monitor.buffer.rejected_out_of_order >= 3
    assert res.completed
    assert not res.contact


def test_fixed_latency_is_reproducible_and_charged(world):
    lat = LatencyModel(mode="fixed", forecast_s=0.02, score_s=0.01, plan_s=0.3, timing_s=0.02)
    cfg = MonitorConfig(predictor="constant_velocity", latency=lat)
    m1, _, r1, _ = world.run(config=cfg)
    m2, _, r2, _ = world.run(config=cfg)
    assert [t.to_dict() for t in m1.transitions] == [t.to_dict() for t in m2.transitions]
    assert r1.plan_latency_max_s == pytest.approx(0.3)
    rec = m1.replans[0]
    assert rec.t_ready_s - rec.t_trigger_s == pytest.approx(0.3)
    # forecast ready -> decision at the drives = scoring + actuation
    assert r1.pred_to_act_p50_s == pytest.approx(0.01 + lat.actuation_s)
    # The person kept moving while the arm thought: commit after ready + timing.
    assert rec.t_commit_s == pytest.approx(rec.t_ready_s + 0.02 + lat.actuation_s)


def test_slow_ticks_are_missed(world):
    lat = LatencyModel(mode="fixed", forecast_s=0.12, score_s=0.01)
    cfg = MonitorConfig(predictor="constant_velocity", latency=lat)
    monitor, log, res, _ = world.run(person=True, person_xy=(3.0, 0.0), config=cfg, t_max_s=3.0)
    assert res.tick_misses >= res.ticks // 2 - 1
    assert res.loop_rate_hz < 6.0


def test_no_rescoring_never_reacts(world):
    cfg = MonitorConfig(predictor="constant_velocity", rescore=False)
    monitor, log, res, planner = world.run(person_xy=(0.0, 0.0), config=cfg)
    assert planner.calls == 0
    assert res.holds == 0
    assert res.contact  # the "static person" baseline walks the arm into them


def test_config_validation():
    with pytest.raises(InputError, match="planner"):
        MonitorConfig(planner="prm")
    with pytest.raises(InputError, match="tick_s"):
        MonitorConfig(tick_s=0.0)
    with pytest.raises(InputError, match="mode"):
        LatencyModel(mode="wall")
    with pytest.raises(InputError, match="predictor"):
        ExecutionMonitor(MonitorConfig(), timing=lambda p: p, planner=lambda *a, **k: None)
