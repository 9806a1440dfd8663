"""Path length + λ_H × APF risk integral, batched and through OMPL's virtuals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from ompl import base as ob

from hrc_ompl.human import neutral_pose
from hrc_ompl.objectives import ApfPathObjective, motion_costs, path_cost
from hrc_ompl.risk import RiskField
from hrc_ompl.robot import CollisionChecker, UR16e, Workcell
from hrc_ompl.spaces import array_to_states, joint_distance, make_ur16e_space
from hrc_ompl.validity import ApfValidityChecker, EdgeResolution, StateEvaluator

Q_B = np.array([2.361, -1.226, 1.7, -2.045, -1.571, -2.352])


@pytest.fixture(scope="module")
def world():
    robot = UR16e()
    checker = CollisionChecker(robot, Workcell())
    field = RiskField(robot, np.repeat(neutral_pose((0.9, 0.3), yaw=math.pi)[None], 11, 0))
    return robot, checker, field, EdgeResolution.for_robot(robot)


def test_cost_is_length_without_risk(world, rng):
    _, checker, _, res = world
    ev = StateEvaluator(checker, None)
    a = rng.uniform(-math.pi, math.pi, (5, 6))
    b = rng.uniform(-math.pi, math.pi, (5, 6))
    np.testing.assert_allclose(motion_costs(ev, a, b, res), joint_distance(a, b))


def test_risk_adds_cost_near_the_person(world):
    _, checker, field, res = world
    ev = StateEvaluator(checker, field)
    near = np.vstack([Q_B, Q_B + 0.1])
    far = near.copy()
    far[:, 0] -= 1.5  # swing the base away from the person
    length = joint_distance(near[0], near[1])
    c_near = motion_costs(ev, near[:1], near[1:], res, risk_weight=0.05)[0]
    c_far = motion_costs(ev, far[:1], far[1:], res, risk_weight=0.05)[0]
    u = field.total(near)
    assert c_near > length
    assert c_far == pytest.approx(length, rel=1e-6)
    # trapezoid over ~U: between 0.05 × min U × length and 0.05 × max U × length
    extra = (c_near - length) / (0.05 * length)
    assert 0.5 * u.min() < extra < 2.0 * u.max()
    # symmetric, and additive over a path
    back = motion_costs(ev, near[1:], near[:1], res, risk_weight=0.05)[0]
    assert back == pytest.approx(c_near, rel=1e-9)
    mid = Q_B + 0.05
    assert path_cost(ev, np.vstack([Q_B, mid, Q_B + 0.1]), res) > 0


def test_ompl_objective_matches_batched(world):
    robot, checker, field, res = world
    space = make_ur16e_space(robot)
    si = ob.SpaceInformation(space)
    vc = ApfValidityChecker(si, checker, field)
    si.setStateValidityChecker(vc)
    si.setup()
    obj = ApfPathObjective(si, vc, risk_weight=0.1, resolution=res)
    sa, sb = array_to_states(np.vstack([Q_B, Q_B + 0.1]), si)
    c = obj.motionCost(sa, sb).value()
    assert c == pytest.approx(obj.motion_cost_batch(Q_B[None], (Q_B + 0.1)[None])[0])
    assert obj.motionCostHeuristic(sa, sb).value() == pytest.approx(joint_distance(Q_B, Q_B + 0.1))
    assert obj.motionCostHeuristic(sa, sb).value() <= c
    assert obj.stateCost(sa).value() == pytest.approx(0.1 * field.total(Q_B)[0])
    assert "APF" in obj.getDescription()
