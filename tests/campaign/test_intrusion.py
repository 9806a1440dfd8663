"""Who closed the distance at a clearance breach: the arm's motion or the person's.

Synthetic loop logs (no simulator): the arm's configurations and the
person's poses are scripted, the ground-truth clearance is computed with the
geometry package's capsule distance matrix (an implementation independent
of the one :func:`breach_attribution` uses), and the monitor's transitions
are written by hand.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hrc_ompl.campaign.runner import (
    ARM_CLOSING_MPS,
    breach_attribution,
    exact_clearance,
    outcome_metrics,
)
from hrc_ompl.execution.loop import LoopLog
from hrc_ompl.execution.trial import REFERENCE_Q
from hrc_ompl.geometry import capsule_distance_matrix
from hrc_ompl.human import HumanModel, neutral_pose
from hrc_ompl.robot import UR16e

DT = 0.004
TARGET = 0.25


@pytest.fixture(scope="module")
def robot():
    return UR16e()


def _clearance(robot, q, poses):
    human = HumanModel()
    caps = robot.capsules(q)
    out = np.empty(len(q))
    for i in range(len(q)):
        segs, radii = human.capsules(poses[i])
        out[i] = capsule_distance_matrix(caps[i], robot.capsule_radii, segs, radii).min()
    return out


def _log(robot, q, poses):
    n = len(q)
    return LoopLog(
        t_s=np.arange(n) * DT,
        q=q,
        q_cmd=q.copy(),
        clearance_m=_clearance(robot, q, poses),
        contact_links=(),
        contact_steps=0,
        dt_s=DT,
        person=poses,
    )


def _tr(t, dst, cause, detail=""):
    return {"t_s": t, "src": "nominal", "dst": dst, "cause": cause, "detail": detail}


def _result(log, transitions):
    return SimpleNamespace(
        log=log,
        transitions=transitions,
        holds=1,
        replans=0,
        protective_stops=0,
        replan_records=[],
        fault_records=[],
        sim_time_s=float(log.t_s[-1]),
    )


def _walk(x0, x1, y, n, n_move):
    """Person poses ``(n, 15, 3)`` walking from ``(x0, y)`` to ``(x1, y)`` in ``n_move`` steps."""
    xs = np.concatenate([np.linspace(x0, x1, n_move), np.full(n - n_move, x1)])
    return np.stack([neutral_pose((x, y), yaw=np.pi) for x in xs])


def _pan(q0, pans):
    q = np.repeat(q0[None], len(pans), axis=0)
    q[:, 0] += pans
    return q


def test_person_approaching_a_held_arm_is_person_initiated(robot, rng):
    n = 400
    poses = _walk(1.3, 0.9, 0.0, n, 250)  # 0.4 m in 1 s: 0.4 m/s
    q = np.repeat(REFERENCE_Q[None], n, axis=0) + rng.normal(0.0, 1e-6, (n, 6))  # drive jitter
    log = _log(robot, q, poses)
    assert log.clearance_m.min() < 0.22  # the person came well inside the target
    trs = [_tr(0.0, "nominal", "start"), _tr(0.1, "hold", "risk above tau")]
    out = outcome_metrics(_result(log, trs), (), TARGET, robot=robot)
    assert out["person_intrusion"] is True
    assert out["person_intrusion_state_rule"] is True
    assert out["missed_hazard"] is False
    assert out["breach_s"] > 0.1
    assert out["breach_moving_s"] == 0.0
    assert out["breach_states"] == "hold"
    assert out["breach_arm_closing_max_mps"] < ARM_CLOSING_MPS
    assert out["breach_person_approach_max_mps"] == pytest.approx(0.4, rel=0.1)


def test_arm_moving_into_a_static_person_is_the_arms_doing(robot):
    n = 300
    poses = np.repeat(neutral_pose((0.9, 0.3), yaw=np.pi)[None], n, axis=0)
    q = _pan(REFERENCE_Q, np.linspace(0.6, -0.1, n))  # swings toward the person, 0.58 rad/s
    log = _log(robot, q, poses)
    assert log.clearance_m[0] > TARGET > log.clearance_m.min()
    trs = [_tr(0.0, "nominal", "start")]
    out = outcome_metrics(_result(log, trs), (), TARGET, robot=robot)
    assert out["person_intrusion"] is False
    assert out["person_intrusion_state_rule"] is False
    assert out["missed_hazard"] is True
    assert out["clearance_ok"] is False
    assert out["breach_arm_closing_max_mps"] > 0.1
    assert abs(out["breach_person_approach_max_mps"]) < 1e-9  # the person never moved


def test_retreat_that_brings_the_arm_closer_counts_against_the_arm(robot):
    """The old state rule excused it (HOLD); the arm's own motion closed the distance."""
    n = 500
    poses = _walk(1.3, 0.85, 0.3, n, 200)  # walks in, then stands
    pans = np.concatenate([np.full(250, 0.3), np.linspace(0.3, -0.1, 250)])
    q = _pan(REFERENCE_Q, pans)
    log = _log(robot, q, poses)
    first = int(np.flatnonzero(log.clearance_m < TARGET)[0])
    assert first < 250  # the person breached first, with the arm at rest
    # the retreat got closer than the person had come
    assert log.clearance_m[250:].min() < log.clearance_m[:250].min() - 0.01
    trs = [
        _tr(0.0, "nominal", "start"),
        _tr(0.2, "hold", "risk above tau"),
        _tr(250 * DT, "hold", "retreat", "retreat: 5 waypoints"),
    ]
    res = _result(log, trs)
    out = outcome_metrics(res, (), TARGET, robot=robot)
    assert out["person_intrusion_state_rule"] is True
    assert out["person_intrusion"] is False
    assert out["missed_hazard"] is True
    assert out["breach_states"] == "hold+retreat"
    att = breach_attribution(log, trs, TARGET, robot=robot)
    blamed = np.flatnonzero(att["arm_fault"])
    assert blamed.min() >= 250  # only the retreat's steps, not the person's walk-in
    assert np.all(att["labels"][blamed] == "retreat")


def test_the_split_is_exact_and_the_fallback_without_poses_is_conservative(robot):
    n = 200
    poses = _walk(1.2, 0.9, 0.3, n, n)
    q = _pan(REFERENCE_Q, np.linspace(0.4, 0.0, n))  # both close in
    log = _log(robot, q, poses)
    att = breach_attribution(log, [], TARGET, robot=robot)
    k = np.flatnonzero(att["breach"])
    k = k[k >= 1]
    assert len(k) > 10
    # arm part + person part = the observed change of clearance, step by step
    total = -(att["arm_closing_mps"][k] + att["person_approach_mps"][k]) * DT
    np.testing.assert_allclose(total, log.clearance_m[k] - log.clearance_m[k - 1], atol=1e-9)
    assert np.all(att["arm_closing_mps"][k] > ARM_CLOSING_MPS)
    assert np.all(att["person_approach_mps"][k] > 0.0)
    np.testing.assert_allclose(exact_clearance(robot, q, poses), log.clearance_m, atol=1e-9)
    # no poses in the log: a breach with the arm moving counts against it
    blind = LoopLog(**{**log.__dict__, "person": None})
    att2 = breach_attribution(blind, [], TARGET, robot=robot)
    assert att2["arm_fault"][k].all()
    assert math.isnan(att2["arm_closing_mps"][k[0]])


def test_stopping_distance_after_a_hold_is_the_persons_entry_into_the_envelope(robot):
    """An arm still decelerating from a hold issued before the breach is excused; the same
    motion under a NOMINAL command, or a stop issued only after the breach began, is not."""
    n = 400
    poses = _walk(1.0, 0.8, 0.3, n, 100)  # the person walks in at 0.5 m/s
    # the arm swings toward the person, decelerating to rest by step 150 (a stop)
    s = np.minimum(np.arange(n), 150) / 150.0
    pans = 0.45 - 0.15 * (1.0 - (1.0 - s) ** 2)
    log = _log(robot, _pan(REFERENCE_Q, pans), poses)
    breach = np.flatnonzero(log.clearance_m < TARGET)
    assert len(breach) > 0
    assert breach[0] < 150, "the breach starts while the arm still moves"
    t_breach = breach[0] * DT
    held_before = [_tr(0.0, "nominal", "start"), _tr(0.0 + DT, "hold", "risk above tau")]
    att = breach_attribution(log, held_before, TARGET, robot=robot)
    assert att["arm_closing_mps"][breach[0]] > ARM_CLOSING_MPS  # the arm did close in
    assert att["stopping_envelope"][breach].all()
    assert not att["arm_fault"].any()
    for trs in (
        [_tr(0.0, "nominal", "start")],  # never told to stop
        [_tr(0.0, "nominal", "start"), _tr(t_breach + 5 * DT, "hold", "risk above tau")],
    ):
        att = breach_attribution(log, trs, TARGET, robot=robot)
        assert att["arm_fault"][breach[0]], trs
