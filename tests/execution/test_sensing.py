"""Perception stream, faults, observation buffer and history resampling."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.execution import (
    CorruptJoints,
    Dropout,
    FrozenStream,
    JointJump,
    LatencySpike,
    Observation,
    ObservationBuffer,
    OutOfOrder,
    PerceptionConfig,
    PerceptionStream,
    PersonTrack,
    fault_from_dict,
)
from hrc_ompl.human import ROOT, neutral_pose


def walking_track(speed=1.0):
    t = np.arange(0, 10.0, 0.1)
    poses = np.stack([neutral_pose((1.0, -3.0 + speed * ti)) for ti in t])
    return PersonTrack(poses, 10.0)


def collect(stream, t_end, dt=0.01):
    out = []
    for k in range(int(round(t_end / dt)) + 1):
        t = k * dt
        out.extend((t, o) for o in stream.poll(t))
    return out


def test_stream_rate_latency_and_preroll():
    cfg = PerceptionConfig(noise_m=0.0, preroll_s=1.0, tracker="none")
    frames = collect(PerceptionStream(walking_track(), cfg), 2.0)
    stamps = np.array([o.stamp_s for _, o in frames])
    arrivals = np.array([t for t, _ in frames])
    assert stamps[0] == pytest.approx(-1.0 + cfg.phase_s)
    assert np.allclose(np.diff(stamps), 0.1)
    late = arrivals[stamps > 0] - stamps[stamps > 0]
    assert np.all((late >= cfg.latency_s - 1e-9) & (late < cfg.latency_s + 0.011))
    # ground truth without noise: the root follows the walk
    _, o = frames[-1]
    assert o.pose[ROOT, 1] == pytest.approx(-3.0 + max(o.stamp_s, 0.0), abs=1e-9)


def test_noise_is_seeded():
    a = collect(PerceptionStream(walking_track(), seed=3), 1.0)
    b = collect(PerceptionStream(walking_track(), seed=3), 1.0)
    c = collect(PerceptionStream(walking_track(), seed=4), 1.0)
    assert np.array_equal(a[-1][1].pose, b[-1][1].pose)
    assert not np.array_equal(a[-1][1].pose, c[-1][1].pose)


def test_faults_shape_the_stream():
    faults = (
        Dropout(1.0, 0.5),
        FrozenStream(2.0, 0.5),
        CorruptJoints(3.0, 0.3, joints=(0, 1)),
        JointJump(4.0, 0.3, offset_m=(0.0, 2.0, 0.0)),
        LatencySpike(5.0, 0.3, extra_s=0.4),
    )
    cfg = PerceptionConfig(noise_m=0.0, preroll_s=0.0, tracker="none")
    frames = collect(PerceptionStream(walking_track(), cfg, faults=faults), 6.0)
    by_stamp = {round(o.stamp_s, 3): (t, o) for t, o in frames}
    assert not any(1.0 <= s < 1.5 for s in by_stamp)
    frozen = [o.pose for s, (_, o) in by_stamp.items() if 2.0 <= s < 2.5]
    assert len(frozen) == 5
    assert all(np.array_equal(p, frozen[0]) for p in frozen)
    corrupt = by_stamp[3.065][1]
    assert not corrupt.mask[0]
    assert not corrupt.mask[1]
    assert corrupt.mask[2:].all()
    jumped = by_stamp[4.065][1]
    assert jumped.pose[ROOT, 1] == pytest.approx(-3.0 + 4.065 + 2.0)
    t_arr, spiked = by_stamp[5.065]
    assert t_arr - spiked.stamp_s == pytest.approx(0.43, abs=0.011)


def test_out_of_order_and_buffer_rejects_old_frames():
    cfg = PerceptionConfig(noise_m=0.0, preroll_s=0.0, tracker="none")
    frames = collect(PerceptionStream(walking_track(), cfg, faults=(OutOfOrder(1.0, 1.0),)), 3.0)
    stamps = [o.stamp_s for _, o in frames]
    assert stamps != sorted(stamps)
    buf = ObservationBuffer()
    for _, o in frames:
        buf.ingest(o)
    assert buf.rejected_out_of_order >= 4


def test_buffer_history_grid_and_gaps():
    buf = ObservationBuffer()
    for k in range(12):
        if k in (5, 6):
            continue  # dropped frames
        buf.ingest(Observation(0.1 * k, neutral_pose((0.1 * k, 0.0))))
    hist, mask, t_ref = buf.history(10)
    assert t_ref == pytest.approx(1.1)
    assert mask.shape == (10, 15)
    assert not mask[3].any()  # frame 5 missing
    assert not mask[4].any()
    assert mask[[0, 1, 2, 5, 6, 7, 8, 9]].all()
    assert hist[-1, ROOT, 0] == pytest.approx(1.1)
    assert buf.age_s(1.3) == pytest.approx(0.2)
    v = buf.person_velocity()
    assert v[ROOT, 0] == pytest.approx(1.0)


def test_buffer_flags_jumps_and_frozen():
    buf = ObservationBuffer(max_joint_speed_mps=5.0)
    p = neutral_pose()
    assert not buf.ingest(Observation(0.0, p)).jump
    assert buf.ingest(Observation(0.1, p + [0.0, 1.0, 0.0])).jump  # 10 m/s
    for k in range(2, 6):
        buf.ingest(Observation(0.1 * k, p + [0.0, 1.0, 0.0]))
    assert buf.frozen_for_s() == pytest.approx(0.4)
    hist, mask, _ = buf.history(30)
    assert mask.any(axis=1).sum() == 5  # history restarted at the jump


def test_fault_from_dict_and_validation():
    f = fault_from_dict(
        {"type": "jump", "t_start_s": 1.0, "duration_s": 0.2, "offset_m": [0, 1, 0]}
    )
    assert isinstance(f, JointJump)
    assert f.offset_m == (0, 1, 0)
    with pytest.raises(InputError, match="fault type"):
        fault_from_dict({"type": "meteor"})
    with pytest.raises(InputError, match="duration_s"):
        Dropout(0.0, 0.0)
    with pytest.raises(InputError, match="NaN or inf"):
        CorruptJoints(value=1.0)
    with pytest.raises(InputError, match="shape"):
        Observation(0.0, np.zeros((14, 3)))


def test_tracker_smooths_noise():
    """What the constant-velocity forecaster sees: frame-to-frame velocity error."""
    raw = PerceptionStream(walking_track(), PerceptionConfig(noise_m=0.02, tracker="none"), seed=1)
    kal = PerceptionStream(walking_track(), PerceptionConfig(noise_m=0.02), seed=1)
    track = walking_track()

    def velocity_rms(stream):
        frames = [o for _, o in collect(stream, 5.0) if o.stamp_s > 1]
        errs = []
        for a, b in zip(frames[:-1], frames[1:], strict=True):
            est = (b.pose - a.pose) / (b.stamp_s - a.stamp_s)
            true = (track.pose_at(b.stamp_s) - track.pose_at(a.stamp_s)) / (b.stamp_s - a.stamp_s)
            errs.append(est - true)
        return float(np.sqrt(np.mean(np.square(errs))))

    assert velocity_rms(kal) < 0.9 * velocity_rms(raw)
