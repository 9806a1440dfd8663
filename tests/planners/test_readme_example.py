"""The README's "use it from your own OMPL code" example, run as a test.

Keep ``example()`` in sync with the README snippet (the body between the
markers is pasted there verbatim).
"""

from __future__ import annotations

import numpy as np


def example():
    # --- README example: start ---
    import numpy as np
    from ompl import geometric as og

    from hrc_ompl.human import neutral_pose
    from hrc_ompl.objectives import ApfPathObjective
    from hrc_ompl.planners import ARRTstar
    from hrc_ompl.risk import RiskField
    from hrc_ompl.robot import CollisionChecker, UR16e, Workcell
    from hrc_ompl.spaces import array_to_states, make_ur16e_space, states_to_array
    from hrc_ompl.validity import ApfValidityChecker, BatchedMotionValidator

    robot = UR16e()
    person = np.repeat(neutral_pose((1.2, 0.0), yaw=np.pi)[None], 11, axis=0)  # now + 1 s
    field = RiskField(robot, person)  # capsule APF over the forecast

    ss = og.SimpleSetup(make_ur16e_space(robot))  # SO2 x 6, steering modulo 2π
    si = ss.getSpaceInformation()
    vc = ApfValidityChecker(si, CollisionChecker(robot, Workcell()), field)  # U < τ
    ss.setStateValidityChecker(vc)
    si.setMotionValidator(BatchedMotionValidator(si, vc))  # one batched call per edge
    ss.setOptimizationObjective(ApfPathObjective(si, vc))  # length + λ_H ∫U ds
    pick = [-3.095, -1.307, 1.818, -2.082, -1.571, -1.524]
    place = [2.361, -1.226, 1.7, -2.045, -1.571, -2.352]
    ss.setStartAndGoalStates(*array_to_states([pick, place], si))
    ss.setPlanner(ARRTstar(si))  # or og.RRTConnect(si), og.BITstar(si), ...
    if ss.solve(1.0):
        path = states_to_array(ss.getSolutionPath().getStates(), si)  # (N, 6) rad
        print(f"{len(path)} waypoints, {ss.getPlanner().nodes_explored} nodes explored")
    # --- README example: end ---
    return ss, path, vc


def test_readme_example_runs(capsys):
    ss, path, vc = example()
    assert ss.haveExactSolutionPath()
    assert path.ndim == 2
    assert path.shape[1] == 6
    assert len(path) >= 2
    assert vc.is_valid_batch(path).all()
    assert "waypoints" in capsys.readouterr().out
    assert np.all(np.abs(path) <= np.pi + 1e-12)
