"""Rerun round trip: write a run recording, read it back with Rerun's own reader."""

from __future__ import annotations

import numpy as np
import pytest
import rerun.chunk

from hrc_ompl.errors import InputError
from hrc_ompl.human import N_JOINTS
from hrc_ompl.viz import (
    APF,
    EVENTS,
    HUMAN_OBSERVED,
    NOMINAL_TOOL_PATH,
    REPLANNED_TOOL_PATH,
    ROBOT_CAPSULES,
    STATE,
    TAU,
    TREE,
    RunRecorder,
    read_recording,
)
from hrc_ompl.viz.recorder import _quat_z_to

HORIZON = 4


def _person(rng, t):
    base = np.array([1.0 + 0.1 * t, 0.5, 1.0])
    return base + rng.normal(0, 0.2, (N_JOINTS, 3))


@pytest.fixture
def recording(tmp_path, rng):
    path = tmp_path / "runs" / "trial.rrd"
    with RunRecorder(path, recording_id="test-run") as rec:
        rec.log_workcell_box("table", [0.7, 0, 0.4], [0.8, 1.2, 0.05])
        rec.log_nominal_tool_path(rng.normal(size=(20, 3)), t=0.0)
        for tick in range(10):
            t = 0.1 * tick
            rec.set_time(t)
            person = _person(rng, t)
            mask = np.ones(N_JOINTS, dtype=bool)
            mask[tick % N_JOINTS] = False  # one occluded joint per tick
            rec.log_human(person, mask=mask)
            rec.log_forecast(person + 0.05 * np.arange(1, HORIZON + 1)[:, None, None])
            segs = rng.normal(size=(7, 2, 3))
            rec.log_robot_capsules(segs, np.full(7, 0.06))
            rec.log_apf(5.0 * tick, tau=20.0)
            rec.log_scalar("clearance_m", 1.0 - 0.05 * tick)
            rec.log_state("nominal" if tick < 5 else "avoid")
            if tick in (3, 6):
                rec.log_event("replan", f"U={5.0 * tick:.1f} > tau=20")
                rec.log_tree(rng.normal(size=(30, 2, 3)))
                rec.log_replanned_tool_path(rng.normal(size=(15, 3)))
            if tick == 4:
                rec.log_event("hold", "decelerating")
        counts = rec.event_counts
    assert counts == {"replan": 2, "hold": 1}
    return path


def test_entity_paths_and_replan_events_round_trip(recording):
    summary = read_recording(recording)
    for entity in (
        ROBOT_CAPSULES,
        HUMAN_OBSERVED,
        NOMINAL_TOOL_PATH,
        REPLANNED_TOOL_PATH,
        TREE,
        APF,
        TAU,
        STATE,
        EVENTS,
        "metrics/clearance_m",
        "world/workcell/table",
        "world/human",  # static annotation context (skeleton connections)
    ):
        assert entity in summary.entity_paths, entity
    for k in range(1, HORIZON + 1):
        assert f"world/human/forecast/{k}" in summary.entity_paths
    assert summary.count_events("replan") == 2
    assert summary.count_events("hold") == 1
    assert summary.events[0].startswith("replan: U=15.0")
    assert summary.states[0] == "nominal"
    assert summary.states[-1] == "avoid"
    assert summary.time_range_s == pytest.approx((0.0, 0.9))
    assert summary.rows[ROBOT_CAPSULES] == 10


def test_raw_rerun_reader_sees_sim_time_only(recording):
    """Checked with Rerun's API directly, not through our summary helper."""
    reader = rerun.chunk.RrdReader(str(recording))
    chunks = reader.stream().to_chunks()
    apf = [c for c in chunks if c.entity_path == "/" + APF and not c.is_static]
    assert sum(c.num_rows for c in apf) == 10
    assert all(set(c.timeline_names) == {"sim_time"} for c in apf)
    values = [v for c in apf for v in c.to_record_batch().to_pydict()["Scalars:scalars"]]
    assert [v[0] for v in values] == [5.0 * k for k in range(10)]
    observed = [c for c in chunks if c.entity_path == "/" + HUMAN_OBSERVED]
    batch = observed[0].to_record_batch().to_pydict()
    assert len(batch["Points3D:positions"][0]) == N_JOINTS - 1  # the occluded joint dropped
    assert "LineStrips3D:strips" in batch


def test_quaternion_maps_z_onto_direction(rng):
    d = rng.normal(size=(50, 3))
    d = np.vstack([d, [[0, 0, 1.0], [0, 0, -1.0]]])
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    q = _quat_z_to(d)
    x, y, z, w = q.T
    # third column of the rotation matrix = image of +Z
    image = np.stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)], axis=1)
    np.testing.assert_allclose(image, d, atol=1e-12)


def test_bad_arguments(tmp_path):
    with pytest.raises(InputError, match="needs a path"):
        RunRecorder(None)
    rec = RunRecorder(tmp_path / "x.rrd")
    with pytest.raises(InputError, match="kind"):
        rec.log_event("bad:kind")
    with pytest.raises(InputError, match="skeleton"):
        rec.log_human(np.zeros((14, 3)))
    rec.close()
    with pytest.raises(InputError, match="closed"):
        rec.log_state("nominal")
