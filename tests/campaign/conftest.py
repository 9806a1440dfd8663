"""Tiny campaign fixtures: short scenes on the kinematic plant (no simulator), fixed latency."""

from __future__ import annotations

import pytest

from hrc_ompl.campaign.params import Uniform
from hrc_ompl.campaign.scenarios import ScenarioSpec, StandMotion
from hrc_ompl.execution.trial import TaskSpec

#: Two legs at full speed: a ~2.5 s task.
SHORT_TASK = TaskSpec(return_home=False, velocity_scale=1.0, acceleration_scale=1.0)


@pytest.fixture(scope="session")
def far_scene() -> ScenarioSpec:
    """A person standing well away from the arm: no risk, no replans."""
    return ScenarioSpec(
        name="far",
        motion=StandMotion(position_m=(Uniform(2.0, 2.5), 1.5), duration_s=8.0),
        t_max_s=8.0,
        task=SHORT_TASK,
    )


@pytest.fixture(scope="session")
def near_scene() -> ScenarioSpec:
    """A person standing across the table, next to the arm's path: holds and replans.

    Not closer: from about 1.1 m the goals themselves are unsafe and the monitor
    waits for the person to leave without calling the planner.
    """
    return ScenarioSpec(
        name="near",
        motion=StandMotion(position_m=(Uniform(1.18, 1.22), 0.0), duration_s=6.0),
        t_max_s=6.0,
        task=SHORT_TASK,
    )
