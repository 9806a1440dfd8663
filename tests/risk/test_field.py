"""RiskField: the triple sum, per-step/total/at_steps, backends, broad phase, inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from risk_scenes import random_scene, walking

from hrc_ompl.errors import InputError
from hrc_ompl.human import JOINT_INDEX, HumanModel, neutral_pose
from hrc_ompl.risk import RiskConfig, RiskField
from hrc_ompl.risk.config import surface_samples

Q_HOME = np.array([0.0, -1.2, 1.3, -1.6, -1.57, 0.0])


def _literal_u(robot, poses_list, cfg, q):
    """U = Σ_i Σ_j Σ_k w_i Φ(d_ijk), written out loop by loop (no package risk code)."""
    human = HumanModel()
    caps = robot.capsules(q)
    pts = surface_samples(caps, np.asarray(robot.capsule_radii), cfg.sample_pattern())
    pts = pts.reshape(caps.shape[0], -1, 3)
    n_s = poses_list[0].shape[0]
    w = cfg.weights_for(n_s)
    caps_h = [human.capsules(p) for p in poses_list]
    out = np.zeros(caps.shape[0])
    for b in range(caps.shape[0]):
        total = 0.0
        for i in range(n_s):
            for p in pts[b]:
                for seg, rad in caps_h:
                    for k in range(seg.shape[1]):
                        a, e = seg[i, k, 0], seg[i, k, 1]
                        ab = e - a
                        t = min(max(np.dot(p - a, ab) / np.dot(ab, ab), 0.0), 1.0)
                        d = np.linalg.norm(p - (a + t * ab)) - rad[i, k]
                        if d < 0:
                            v = 2.0
                        elif d <= cfg.d_th_m:
                            v = math.cos(math.pi * d / (2 * cfg.d_th_m))
                        else:
                            v = 0.0
                        total += w[i] * v
        out[b] = total
    return out


def test_total_equals_a_literal_triple_loop(robot, rng):
    for trial in range(3):
        people, _ = random_scene(rng, n_people=1 + trial % 2, n_steps=4)
        cfg = RiskConfig(backend="numpy", samples_per_capsule=6, d_th_m=0.5)
        q = rng.uniform(-np.pi, np.pi, (3, 6))
        expect = _literal_u(robot, people, cfg, q)
        got = RiskField(robot, people, cfg).total(q)
        np.testing.assert_allclose(got, expect, rtol=1e-9, atol=1e-9)
    assert np.any(expect > 0)


def _scene_fields(robot, rng, **kw):
    people, spread = random_scene(rng, n_people=2, spread_ok=True)
    mask = [np.ones((11, 15), bool) for _ in people]
    mask[0][3:5, JOINT_INDEX["LWPS"]] = False
    return people, dict(mask=mask, spread=spread, **kw)


@pytest.mark.parametrize("backend", ["numba", "torch", "reference"])
def test_backends_agree(robot, rng, backend):
    people, kw = _scene_fields(robot, rng)
    q = rng.uniform(-np.pi, np.pi, (4 if backend == "reference" else 64, 6))
    q[0] = Q_HOME
    ref = RiskField(robot, people, RiskConfig(backend="numpy"), **kw)
    fld = RiskField(robot, people, RiskConfig(backend=backend), **kw)
    np.testing.assert_allclose(fld.per_step(q), ref.per_step(q), rtol=1e-9, atol=1e-6)
    steps = rng.integers(0, 11, q.shape[0])
    np.testing.assert_allclose(fld.at_steps(q, steps), ref.at_steps(q, steps), atol=1e-6)
    np.testing.assert_allclose(fld.clearance(q), ref.clearance(q), atol=1e-9)
    assert ref.total(q).max() > 1.0  # the scene is not trivially empty


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_broad_phase_on_equals_off(robot, rng, backend):
    people, kw = _scene_fields(robot, rng)
    q = rng.uniform(-np.pi, np.pi, (200 if backend == "numba" else 100, 6))
    on = RiskField(robot, people, RiskConfig(backend=backend, broad_phase=True), **kw)
    off = RiskField(robot, people, RiskConfig(backend=backend, broad_phase=False), **kw)
    # a culled (link, pair) adds exactly 0.0; the numba kernel sums a pair's live
    # links run by run, so only the association of the sum (rounding) may differ
    np.testing.assert_allclose(on.per_step(q), off.per_step(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(on.total(q), off.total(q), rtol=1e-12, atol=1e-12)


def test_culling_is_exact_when_the_person_wraps_the_arm(robot, rng):
    # every link within reach of most capsules: culling decides pair by pair
    caps = robot.capsules(Q_HOME)[0]
    centre = 0.5 * (caps[:, 0] + caps[:, 1]).mean(axis=0)
    wrap = walking(centre[:2], (0.3, -0.2), yaw=1.0)
    wrap[..., 2] += centre[2] - wrap[0, JOINT_INDEX["L3"], 2]
    q = Q_HOME + rng.normal(0.0, 0.3, (60, 6))
    on = RiskField(robot, wrap)
    off = RiskField(robot, wrap, RiskConfig(broad_phase=False))
    ref = RiskField(robot, wrap, RiskConfig(backend="numpy"))
    np.testing.assert_allclose(on.per_step(q), off.per_step(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(on.per_step(q), ref.per_step(q), rtol=1e-9, atol=1e-6)
    assert np.all(on.total(q) > 20.0)


@pytest.mark.parametrize(("n", "ppr"), [(6, 4), (10, 4), (8, 3), (26, 6)])
def test_sample_counts_that_need_padding_agree_with_numpy(robot, rng, n, ppr):
    people, kw = _scene_fields(robot, rng)
    cfg = {"samples_per_capsule": n, "points_per_ring": ppr}
    q = rng.uniform(-np.pi, np.pi, (40, 6))
    q[0] = Q_HOME
    fast = RiskField(robot, people, RiskConfig(**cfg), **kw)
    ref = RiskField(robot, people, RiskConfig(backend="numpy", **cfg), **kw)
    np.testing.assert_allclose(fast.per_step(q), ref.per_step(q), rtol=1e-9, atol=1e-6)
    assert ref.total(q).max() > 1.0


def test_current_kernel_matches_the_first_one(robot, rng):
    people, kw = _scene_fields(robot, rng)
    q = rng.uniform(-np.pi, np.pi, (300, 6))
    new = RiskField(robot, people, RiskConfig(parallel=False), **kw)
    old = RiskField(robot, people, RiskConfig(backend="numba_v1"), **kw)
    np.testing.assert_allclose(new.per_step(q), old.per_step(q), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(new.total(q), old.total(q), rtol=1e-12, atol=1e-12)
    steps = rng.integers(0, 11, q.shape[0])
    np.testing.assert_allclose(new.at_steps(q, steps), old.at_steps(q, steps), rtol=1e-12)
    np.testing.assert_array_equal(new.exceeds(q), old.exceeds(q))
    np.testing.assert_array_equal(new.clearance(q), old.clearance(q))


def test_per_step_sums_to_total_and_at_steps_picks_the_step(robot, rng):
    people, kw = _scene_fields(robot, rng)
    f = RiskField(robot, people, **kw)
    q = rng.uniform(-np.pi, np.pi, (50, 6))
    ps = f.per_step(q)
    assert ps.shape == (50, 11)
    np.testing.assert_allclose(ps.sum(axis=1), f.total(q), rtol=1e-12)
    steps = np.arange(50) % 11
    np.testing.assert_allclose(f.at_steps(q, steps), ps[np.arange(50), steps], rtol=1e-12)
    np.testing.assert_allclose(f.at_steps(q, 4), ps[:, 4], rtol=1e-12)
    # a static trajectory scored step by step is the static total
    traj = np.repeat(q[:1], 11, axis=0)
    assert f.at_steps(traj, np.arange(11)).sum() == pytest.approx(f.total(q[0])[0])


def test_weights_behave_as_documented(robot):
    still = np.stack([neutral_pose((0.9, 0.0), yaw=np.pi)] * 11)
    q = Q_HOME[None]
    base = RiskField(robot, still)
    one_step = RiskField(robot, still[:1], RiskConfig(weights=(1.0,)))
    # default weights sum to 1: a person standing still scores the one-step sum
    assert base.total(q)[0] == pytest.approx(one_step.total(q)[0], rel=1e-12)
    np.testing.assert_allclose(base.per_step(q)[0], base.weights * one_step.total(q)[0])
    assert np.all(np.diff(base.weights) < 0)
    w = np.zeros(11)
    w[3] = 2.5
    f = RiskField(robot, still, RiskConfig(weights=tuple(w)))
    ps = f.per_step(q)[0]
    assert ps[3] == pytest.approx(2.5 * one_step.total(q)[0])
    assert np.all(ps[np.arange(11) != 3] == 0.0)


def test_walking_toward_the_arm_rises_monotonically_and_crosses_tau_before_contact(robot):
    q = Q_HOME[None]
    caps = robot.capsules(q)[0]
    target = 0.5 * (caps[:, 0, :2] + caps[:, 1, :2]).mean(axis=0)
    direction = np.array([0.6, 0.8])
    totals, clear = [], []
    for s in np.linspace(2.5, 0.0, 126):
        still = walking(target + s * direction, (0.0, 0.0), yaw=math.atan2(-0.8, -0.6))
        f = RiskField(robot, still)
        totals.append(f.total(q)[0])
        clear.append(f.clearance(q, steps=0)[0])
        if clear[-1] <= 0:
            break
    totals, clear = np.array(totals), np.array(clear)
    assert clear[-1] <= 0, "the person must reach the arm in this scene"
    assert totals[0] == 0.0
    assert np.all(np.diff(totals) >= -1e-9)
    first = np.flatnonzero(totals >= 20.0)[0]
    assert clear[first] > 0.25, f"U crossed tau only at {clear[first]:.3f} m"
    assert clear[first] < 0.6


def test_a_person_walking_toward_the_arm_is_flagged_earlier_than_one_standing(robot):
    q = Q_HOME[None]
    yaw = math.pi
    standing = RiskField(robot, walking((1.3, -0.2), (0.0, 0.0), yaw=yaw)).total(q)[0]
    approaching = RiskField(robot, walking((1.3, -0.2), (-1.2, 0.0), yaw=yaw)).total(q)[0]
    leaving = RiskField(robot, walking((1.3, -0.2), (1.2, 0.0), yaw=yaw)).total(q)[0]
    assert approaching > standing >= leaving


def test_several_people_add_up(robot, rng):
    people, _ = random_scene(rng, n_people=3)
    q = rng.uniform(-np.pi, np.pi, (40, 6))
    together = RiskField(robot, people)
    alone = [RiskField(robot, [p]) for p in people]
    np.testing.assert_allclose(together.total(q), sum(f.total(q) for f in alone), rtol=1e-12)
    np.testing.assert_allclose(
        together.clearance(q), np.min([f.clearance(q) for f in alone], axis=0), rtol=1e-12
    )
    stacked = RiskField(robot, np.stack(people))
    np.testing.assert_allclose(stacked.total(q), together.total(q))
    cp = together.closest_pairs(q)
    assert set(np.unique(cp.person)) <= {0, 1, 2}
    np.testing.assert_allclose(cp.distance, together.clearance(q), atol=1e-12)


def test_closest_pairs_points_are_consistent(robot, rng):
    people, _ = random_scene(rng)
    f = RiskField(robot, people)
    q = rng.uniform(-np.pi, np.pi, (30, 6))
    cp = f.closest_pairs(q)
    far = cp.distance > 0
    gap = np.linalg.norm(cp.human_point - cp.robot_point, axis=-1)
    np.testing.assert_allclose(gap[far], cp.distance[far], atol=1e-9)
    assert np.all((cp.step >= 0) & (cp.step < 11))
    assert np.all((cp.link >= 0) & (cp.link < len(robot.capsule_radii)))
    np.testing.assert_allclose(f.closest_pairs(q, steps=2).distance, f.clearance(q, steps=2))


def test_any_object_with_capsules_and_radii_works(stand_in):
    f = RiskField(stand_in, walking((1.1, 0.0), (-0.5, 0.0)))
    q = np.zeros((2, 6))
    q[1, 0] = math.pi  # arm turned away from the person
    u = f.total(q)
    assert u[0] > u[1] >= 0.0
    g = RiskField(stand_in, walking((1.1, 0.0), (-0.5, 0.0)), RiskConfig(backend="numpy"))
    np.testing.assert_allclose(u, g.total(q), rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------- safety


def test_occluded_wrist_inflates_and_never_lowers_risk(robot, rng):
    poses = walking((0.9, 0.1), (-0.3, 0.0))
    mask = np.ones((11, 15), bool)
    wrist = JOINT_INDEX["RWPS"]
    mask[:6, wrist] = False
    hidden = poses.copy()
    hidden[~mask] = np.nan
    seen = RiskField(robot, poses)
    occl = RiskField(robot, hidden, mask=mask)
    forearm = 7
    assert np.all(occl.human_radii[:6, forearm] > seen.human_radii[:6, forearm] + 0.1)
    np.testing.assert_allclose(occl.human_radii[6:, forearm], seen.human_radii[6:, forearm])
    q = rng.uniform(-np.pi, np.pi, (300, 6))
    assert np.all(occl.total(q) >= seen.total(q) - 1e-9)
    assert np.all(occl.clearance(q) <= seen.clearance(q) + 1e-9)


def test_all_joints_missing_holds(robot):
    poses = np.full((11, 15, 3), np.nan)
    f = RiskField(robot, poses, mask=np.zeros((11, 15), bool))
    q = np.stack([Q_HOME, -Q_HOME])
    assert np.all(f.total(q) == np.inf)
    assert np.all(f.per_step(q) == np.inf)
    assert np.all(f.at_steps(q, [0, 3]) == np.inf)
    assert np.all(f.clearance(q) == -np.inf)
    assert not f.is_safe(q).any()
    # one person unknown among several: still hold
    g = RiskField(
        robot, [walking((2.0, 2.0), (0, 0)), poses], mask=[None, np.zeros((11, 15), bool)]
    )
    assert np.all(g.total(q) == np.inf)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("backend", ["numba", "numpy", "torch"])
def test_non_finite_forecast_is_never_safe(robot, bad, backend):
    far = walking((3.0, 3.0), (0.0, 0.0))  # far away: would score 0
    q = Q_HOME[None]
    assert RiskField(robot, far, RiskConfig(backend=backend)).total(q)[0] == 0.0
    for where in [(10, 6, 0), (0, 8, 2)]:
        broken = far.copy()
        broken[where] = bad
        f = RiskField(robot, broken, RiskConfig(backend=backend))
        assert f.total(q)[0] == np.inf
        assert not np.isfinite(f.clearance(q)[0])
    spread = np.zeros((11, 15))
    spread[4, 2] = np.nan if np.isnan(bad) else np.inf
    assert RiskField(robot, far, spread=spread).total(q)[0] == np.inf
    # a masked-out non-finite joint is filled (finite), never below the truth
    near = walking((0.8, 0.0), (-0.4, 0.0))
    mask = np.ones((11, 15), bool)
    mask[5, 6] = False
    broken = near.copy()
    broken[5, 6] = bad
    filled = RiskField(robot, broken, RiskConfig(backend=backend), mask=mask).total(q)[0]
    truth = RiskField(robot, near, RiskConfig(backend=backend)).total(q)[0]
    assert np.isfinite(filled)
    assert filled >= truth > 0


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda r: RiskField(r, np.zeros((11, 14, 3))), "poses"),
        (lambda r: RiskField(r, np.zeros((0, 15, 3))), "empty horizon"),
        (lambda r: RiskField(r, []), "at least one person"),
        (lambda r: RiskField(r, [np.zeros((11, 15, 3)), np.zeros((5, 15, 3))]), "same number"),
        (lambda r: RiskField(r, np.zeros((11, 15, 3)), mask=np.ones((11, 14), bool)), "mask"),
        (lambda r: RiskField(r, np.zeros((11, 15, 3)), spread=-np.ones((11, 15))), "spread"),
        (lambda r: RiskField(r, np.zeros((11, 15, 3)), spread=np.ones((10, 15))), "spread"),
        (lambda r: RiskField(r, np.zeros((11, 15, 3)), extra_m=-np.ones(15)), "extra_m"),
        (lambda r: RiskField(r, np.zeros((11, 15, 3)), RiskConfig(weights=(1.0, 0.5))), "weights"),
        (lambda r: RiskField(object(), np.zeros((11, 15, 3))), "capsules"),
    ],
)
def test_bad_construction(robot, make, match):
    with pytest.raises(InputError, match=match):
        make(robot)


class _NegativeRadii:
    capsule_radii = np.array([0.1, -0.05])

    def capsules(self, q):
        return np.zeros((len(q), 2, 2, 3))


def test_bad_calls(robot):
    f = RiskField(robot, walking((1.0, 0.0), (0.0, 0.0)))
    with pytest.raises(InputError, match="q"):
        f.total(np.zeros((3, 5)))
    with pytest.raises(InputError, match="NaN"):
        f.total(np.full(6, np.nan))
    with pytest.raises(InputError, match="steps"):
        f.at_steps(np.zeros((2, 6)), [0, 11])
    with pytest.raises(InputError, match="steps"):
        f.at_steps(np.zeros((2, 6)), [0, 1, 2])
    with pytest.raises(InputError, match="capsules"):
        f.total(capsules=np.zeros((2, 3, 2, 3)))
    with pytest.raises(InputError, match="exactly one"):
        f.total()
    with pytest.raises(InputError, match="capsule_radii"):
        RiskField(_NegativeRadii(), np.zeros((11, 15, 3)))
    with pytest.raises(ValueError, match="d_th"):
        RiskConfig(d_th_m=0.0)


def test_single_configuration_and_capsules_input(robot):
    f = RiskField(robot, walking((0.8, 0.0), (-0.5, 0.0)))
    one = f.total(Q_HOME)
    assert one.shape == (1,)
    caps = robot.capsules(Q_HOME[None])
    assert f.total(capsules=caps)[0] == one[0]
    assert f.tau == 20.0


def test_exceeds_matches_total_against_tau(robot, rng):
    people = [walking((0.9, 0.3), (-0.5, 0.0)), walking((-1.0, -0.6), (0.0, 0.4))]
    for backend, n in (("numba", 300), ("numpy", 50), ("numba_v1", 100)):
        q = rng.uniform(-np.pi, np.pi, (n, 6))
        f = RiskField(robot, people, RiskConfig(backend=backend))
        u = f.total(q)
        assert 0 < np.mean(u >= f.tau) < 1
        np.testing.assert_array_equal(f.exceeds(q), u >= f.tau)
        np.testing.assert_array_equal(f.is_safe(q), u < f.tau)
        np.testing.assert_array_equal(f.exceeds(q, threshold=5.0), u >= 5.0)


def test_exceeds_decides_exactly_at_the_threshold(robot, rng):
    # thresholds equal to (or one ulp around) a configuration's own total
    people = [walking((0.9, 0.3), (-0.5, 0.0))]
    q = rng.uniform(-np.pi, np.pi, (400, 6))
    f = RiskField(robot, people)
    u = f.total(q)
    for thr in (u[u > 0][:5]).tolist() + [0.0, 1e-300]:
        for t in (np.nextafter(thr, -np.inf), thr, np.nextafter(thr, np.inf)):
            np.testing.assert_array_equal(f.exceeds(q, threshold=t), u >= t)
    np.testing.assert_array_equal(f.exceeds(q, threshold=-1.0), np.ones(400, bool))
    np.testing.assert_allclose(u, f.per_step(q).sum(axis=1), rtol=1e-13, atol=1e-300)


def test_parallel_kernel_is_bit_identical(robot, rng):
    from hrc_ompl.risk import _numba

    people, kw = _scene_fields(robot, rng)
    q = rng.uniform(-np.pi, np.pi, (_numba.PARALLEL_MIN_BATCH + 100, 6))
    serial = RiskField(robot, people, RiskConfig(parallel=False), **kw)
    par = RiskField(robot, people, RiskConfig(parallel=True), **kw)
    auto = RiskField(robot, people, RiskConfig(), **kw)
    np.testing.assert_array_equal(par.per_step(q), serial.per_step(q))
    np.testing.assert_array_equal(par.total(q), serial.total(q))
    np.testing.assert_array_equal(auto.total(q), serial.total(q))
    np.testing.assert_array_equal(par.exceeds(q), serial.exceeds(q))
    steps = rng.integers(0, 11, q.shape[0])
    np.testing.assert_array_equal(par.at_steps(q, steps), serial.at_steps(q, steps))
    assert not _numba.use_threads(True, _numba.PARALLEL_MIN_BATCH - 1)
    assert not _numba.use_threads(False, 10**6)


@pytest.mark.gpu
def test_torch_on_cuda_agrees(robot, rng):
    people, kw = _scene_fields(robot, rng)
    q = rng.uniform(-np.pi, np.pi, (512, 6))
    ref = RiskField(robot, people, RiskConfig(backend="numba"), **kw)
    gpu = RiskField(robot, people, RiskConfig(backend="torch", device="cuda"), **kw)
    np.testing.assert_allclose(gpu.per_step(q), ref.per_step(q), rtol=1e-9, atol=1e-6)
