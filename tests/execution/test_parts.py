"""The real components as the monitor sees them: SSM margin, predictor fallback, plain SSM."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from hrc_ompl.execution import parts
from hrc_ompl.execution.methods import method_config
from hrc_ompl.execution.trial import run_trial, walk_by_trial
from hrc_ompl.human import neutral_pose
from hrc_ompl.robot import CollisionChecker, UR16e, Workcell


@pytest.fixture(scope="module")
def robot():
    return UR16e()


def test_ssm_margin_falls_with_distance_and_approach_speed(robot):
    ssm = parts.make_ssm(robot)
    q = np.array([np.pi, -1.3, 1.9, -2.2, -np.pi / 2, 0.0])
    still = np.zeros((15, 3))
    far = ssm(q, np.zeros(6), neutral_pose((2.5, 0.0), yaw=np.pi), still)
    near = ssm(q, np.zeros(6), neutral_pose((1.2, 0.0), yaw=np.pi), still)
    assert far.separation_m > near.separation_m > 0
    assert far.margin_m > near.margin_m
    # Find the pan direction that moves the arm toward the person standing at +x, y=0.
    pose = neutral_pose((1.2, 0.0), yaw=np.pi)
    qd = np.array([1.0, 0, 0, 0, 0, 0])
    toward = min((ssm(q, s * qd, pose, still) for s in (1.0, -1.0)), key=lambda r: r.margin_m)
    assert toward.margin_m < near.margin_m
    assert toward.terms["robot_speed_mps"] > 0
    assert toward.protective_distance_m > near.protective_distance_m


def test_default_predictor_falls_back_with_a_warning(monkeypatch, caplog):
    import hrc_ompl.forecast as forecast

    def missing():
        raise FileNotFoundError("default.pt")

    monkeypatch.setattr(forecast, "load_default_predictor", missing)
    with caplog.at_level(logging.WARNING, logger="hrc_ompl.execution.parts"):
        pred = parts.resolve_predictor("default")
    assert type(pred).__name__ == "ConstantVelocityPredictor"
    assert "falling back to constant velocity" in caplog.text


def test_plain_ssm_stops_and_never_replans(robot):
    cfg = walk_by_trial(monitor=method_config("ssm"), plant="kinematic", method="ssm")
    res = run_trial(cfg, seed=0, robot=robot, checker=CollisionChecker(robot, Workcell()))
    assert res.replans == 0
    assert res.protective_stops >= 1
    assert res.completed
    assert not res.contact
    assert res.task_time_s > res.nominal_task_time_s
