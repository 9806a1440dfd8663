"""FK of the URDF chain: textbook DH, numba == numpy == torch, shapes and input errors."""

from __future__ import annotations

import numpy as np
import pytest

from hrc_ompl.errors import InputError
from hrc_ompl.robot import UR16e, load_robot, wrap_angle
from hrc_ompl.robot.limits import clip_to_limits, within_limits

# Textbook UR16e standard DH (DESIGN.md) -- the reference, not used by the library.
D = (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
A = (0.0, -0.4784, -0.36, 0.0, 0.0, 0.0)
ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)


def dh(theta, d, a, alpha):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1],
        ]
    )


def dh_frames(q):
    """DH frames 0..6 in the base frame for one configuration."""
    T = [np.eye(4)]
    for i in range(6):
        T.append(T[-1] @ dh(q[i], D[i], A[i], ALPHA[i]))
    return T


@pytest.fixture(scope="module")
def robot():
    return UR16e()


def test_model_facts(robot):
    assert robot.joint_names == (
        "shoulder_pan_joint",
        "shoulder_lift_joint",
        "elbow_joint",
        "wrist_1_joint",
        "wrist_2_joint",
        "wrist_3_joint",
    )
    np.testing.assert_allclose(robot.lower, -2 * np.pi)
    np.testing.assert_allclose(robot.upper, 2 * np.pi)
    deg = np.pi / 180
    np.testing.assert_allclose(robot.velocity_limits, [120 * deg] * 2 + [180 * deg] * 4)
    assert robot.link_names[0] == "base_link"
    assert robot.link_names[-1] == "tool0"
    assert len(robot.capsule_links) == 7
    assert "tool0" not in robot.capsule_links
    assert np.all((robot.capsule_radii > 0.04) & (robot.capsule_radii < 0.1))
    assert 30.0 < robot.chain.masses.sum() < 36.0, "UR16e weighs about 33 kg"


def test_tool_pose_equals_textbook_dh(robot, rng):
    q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(200, 6))
    T = robot.tool_pose(q)
    for qq, TT in zip(q, T, strict=True):
        np.testing.assert_allclose(TT, dh_frames(qq)[6], atol=1e-12)


def test_link_frames_are_dh_frames_rotated_by_theta(robot, rng):
    """URDF link i = DH frame i-1 rotated by theta_i about z (the URDF's stated convention)."""
    q = rng.uniform(-np.pi, np.pi, size=(20, 6))
    poses = robot.link_poses(q)
    for qq, P in zip(q, poses, strict=True):
        F = dh_frames(qq)
        np.testing.assert_allclose(P[0], np.eye(4), atol=1e-12)
        for i in range(6):
            Rz = dh(qq[i], 0.0, 0.0, 0.0)
            np.testing.assert_allclose(P[1 + i], F[i] @ Rz, atol=1e-12)
        np.testing.assert_allclose(P[7], F[6], atol=1e-12)


def test_numba_equals_numpy(robot, rng):
    ref = UR16e(backend="numpy")
    q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(1000, 6))
    for name in ("link_poses", "capsules", "tool_pose"):
        np.testing.assert_allclose(getattr(robot, name)(q), getattr(ref, name)(q), atol=1e-13)


def test_shapes_and_single_vector(robot):
    q = np.zeros(6)
    assert robot.link_poses(q).shape == (1, 8, 4, 4)
    assert robot.capsules(q).shape == (1, 7, 2, 3)
    assert robot.tool_pose(q).shape == (1, 4, 4)
    assert robot.capsules(np.zeros((5, 6))).shape == (5, 7, 2, 3)
    assert robot.capsules(np.zeros((0, 6))).shape == (0, 7, 2, 3)
    # batch size not a multiple of the kernel chunk
    q = np.random.default_rng(3).uniform(-3, 3, size=(517, 6))
    np.testing.assert_allclose(robot.capsules(q)[-1], robot.capsules(q[-1])[0], atol=1e-15)


def test_capsules_sit_on_their_links(robot, rng):
    """Each capsule's end points are its URDF-local points carried by the link pose."""
    q = rng.uniform(-np.pi, np.pi, size=(10, 6))
    poses = robot.link_poses(q)
    caps = robot.capsules(q)
    for c, link in enumerate(robot.capsule_links):
        k = robot.link_names.index(link)
        local = np.c_[robot.capsule_local[c], np.ones(2)]
        expect = np.einsum("bij,ej->bei", poses[:, k], local)[..., :3]
        np.testing.assert_allclose(caps[:, c], expect, atol=1e-13)


def test_upright_pose_points_up(robot):
    T = robot.tool_pose(robot.upright)[0]
    # candle: flange straight above the base, about d1 + |a2| + |a3| + d5 high
    assert T[2, 3] == pytest.approx(0.1807 + 0.4784 + 0.36 + 0.11985, abs=1e-9)


@pytest.mark.parametrize(
    ("q", "message"),
    [
        (np.zeros(5), r"q must have shape \(6,\) or \(B, 6\), got \(5,\)"),
        (np.zeros((3, 7)), r"got \(3, 7\)"),
        (np.zeros((2, 3, 6)), r"got \(2, 3, 6\)"),
        (np.array([0, 0, np.nan, 0, 0, 0]), "NaN/inf"),
        (np.array([[0, 0, 0, np.inf, 0, 0]]), "NaN/inf"),
        ("abc", "numeric"),
    ],
)
def test_bad_q_raises_input_error(robot, q, message):
    for fn in (robot.link_poses, robot.capsules, robot.tool_pose):
        with pytest.raises(InputError, match=message):
            fn(q)


def test_torch_equals_numpy(robot, rng):
    torch = pytest.importorskip("torch")
    tk = robot.torch_kinematics()
    q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(300, 6))
    qt = torch.as_tensor(q)
    assert tk.capsules(qt).dtype == torch.float64
    np.testing.assert_allclose(tk.capsules(qt).numpy(), robot.capsules(q), atol=1e-13)
    np.testing.assert_allclose(tk.tool_pose(qt).numpy(), robot.tool_pose(q), atol=1e-13)
    np.testing.assert_allclose(tk.link_poses(qt).numpy(), robot.link_poses(q), atol=1e-13)
    np.testing.assert_allclose(tk.capsule_radii.numpy(), robot.capsule_radii)
    assert tk.capsules(qt[0]).shape == (1, 7, 2, 3)
    with pytest.raises(InputError, match="NaN/inf"):
        tk.capsules(torch.full((2, 6), float("nan")))
    with pytest.raises(InputError, match=r"got \(2, 5\)"):
        tk.capsules(torch.zeros(2, 5))


@pytest.mark.gpu
def test_torch_cuda_equals_numpy(robot, rng):
    torch = pytest.importorskip("torch")
    tk = robot.torch_kinematics("cuda")
    q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(300, 6))
    np.testing.assert_allclose(
        tk.capsules(torch.as_tensor(q, device="cuda")).cpu().numpy(), robot.capsules(q), atol=1e-12
    )


def test_wrap_and_limits(robot):
    x = np.array([-3 * np.pi, -np.pi, 0.0, np.pi - 1e-9, np.pi, 2 * np.pi + 0.5])
    w = wrap_angle(x)
    assert np.all((w >= -np.pi) & (w < np.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(x), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(x), atol=1e-12)
    assert w[3] == pytest.approx(np.pi - 1e-9)
    assert w[4] == pytest.approx(-np.pi)
    q = np.array([[0.0] * 6, [7.0, 0, 0, 0, 0, 0], [np.nan, 0, 0, 0, 0, 0]])
    np.testing.assert_array_equal(robot.within_limits(q), [True, False, False])
    np.testing.assert_array_equal(within_limits(q[1], robot.lower, robot.upper, tol=1.0), True)
    np.testing.assert_allclose(robot.clip_to_limits(q[:2])[1, 0], 2 * np.pi)
    with pytest.raises(InputError, match=r"q must have shape \(\.\.\., 6\)"):
        clip_to_limits(np.zeros(4), robot.lower, robot.upper)


def test_load_robot(robot):
    r = load_robot("ur16e")
    assert isinstance(r, UR16e)
    r2 = load_robot(robot.urdf_path, backend="numpy")
    assert isinstance(r2, UR16e)
    assert r2.backend == "numpy"
    with pytest.raises(InputError, match="name_or_path"):
        load_robot("kuka")


def test_capsule_chain_has_no_gaps(robot, rng):
    """Capsules of consecutive links overlap in every configuration, and the flange is covered."""
    from hrc_ompl.robot import _collision_kernels as ck

    q = rng.uniform(-np.pi, np.pi, size=(200, 6))
    caps = robot.capsules(q)
    r = robot.capsule_radii
    for b in range(len(q)):
        for i in range(len(r) - 1):
            d = ck.segseg_dist(caps[b, i, 0], caps[b, i, 1], caps[b, i + 1, 0], caps[b, i + 1, 1])
            assert d <= r[i] + r[i + 1], (robot.capsule_links[i], robot.capsule_links[i + 1], d)
    flange = robot.tool_pose(q)[:, :3, 3]
    p0, p1 = caps[:, -1, 0], caps[:, -1, 1]
    t = np.clip(np.einsum("bi,bi->b", flange - p0, p1 - p0) / np.sum((p1 - p0) ** 2, axis=1), 0, 1)
    gap = np.linalg.norm(flange - (p0 + t[:, None] * (p1 - p0)), axis=1)
    assert np.all(gap <= r[-1])


def test_payload_capsule_rides_on_the_flange():
    from hrc_ompl.errors import InputError
    from hrc_ompl.robot import UR16e

    robot = UR16e()
    payload = robot.with_payload([[0.0, 0.0, 0.0], [0.0, 0.0, 0.2]], 0.045)
    q = robot.random_configurations(20, 0)
    caps, caps_p = robot.capsules(q), payload.capsules(q)
    np.testing.assert_array_equal(caps_p[:, : caps.shape[1]], caps)
    tool = robot.tool_pose(q)
    np.testing.assert_allclose(caps_p[:, -1, 0], tool[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(caps_p[:, -1, 1], tool[:, :3, 3] + 0.2 * tool[:, :3, 2], atol=1e-12)
    assert payload.capsule_links[-1] == "tool0"
    assert payload.payload_capsules == 1
    assert len(robot.capsule_links) == caps.shape[1]  # the original is unchanged
    for bad in ([[0, 0, 0]], [[0, 0, 0], [0, 0, np.nan]]):
        with pytest.raises(InputError):
            robot.with_payload(bad, 0.05)
    with pytest.raises(InputError):
        robot.with_payload([[0, 0, 0], [0, 0, 0.1]], 0.0)
