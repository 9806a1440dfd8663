"""Kernel throughput: batched UR16e FK, segment–segment distances, collision checks.

``hrc-ompl bench kernels [--json]`` measures, on this machine:

- ``fk_configs_per_s``: :meth:`UR16e.link_poses` (every link frame) for a
  batch of ``--batch`` configurations (default 10 000), numba backend;
  also the fused FK + capsule kernel, the tool pose, the numpy and the torch
  (CPU, float64) paths;
- ``segseg_pairs_per_s``: :func:`hrc_ompl.geometry.segment_segment_distance_matrix`
  on robot-capsule x human-capsule shaped inputs;
- ``fcl_checks_per_s``: python-fcl ``in_collision`` (workcell + self) per
  configuration, and the analytic numba checker for comparison.

Every figure is the median of ``--repeats`` timed calls after an untimed
warm-up (numba compilation or cache load).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time
from collections.abc import Callable

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--batch", type=int, default=10_000, help="FK batch size B")
    parser.add_argument("--repeats", type=int, default=7, help="timed calls per figure")
    parser.add_argument(
        "--fcl-configs", type=int, default=300, help="configurations per python-fcl timing"
    )
    parser.add_argument(
        "--segseg-rows",
        type=int,
        default=7 * 2000,
        help="rows of the segment distance matrix (robot capsules x configurations)",
    )
    parser.add_argument(
        "--segseg-cols",
        type=int,
        default=165,
        help="columns (human capsules x forecast steps, 15 x 11)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the random inputs")
    parser.add_argument("--no-torch", action="store_true", help="skip the torch FK timing")


def _median_rate(fn: Callable[[], object], items: int, repeats: int) -> float:
    fn()  # warm-up: compile / load the numba cache / first-touch memory
    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return items / statistics.median(times)


def run(args: argparse.Namespace) -> dict:
    from hrc_ompl.robot import CollisionChecker, UR16e

    rng = np.random.default_rng(args.seed)
    robot = UR16e()
    ref = UR16e(backend="numpy")
    B = int(args.batch)
    reps = int(args.repeats)
    q = robot.random_configurations(B, rng)
    out: dict = {
        "batch": B,
        "repeats": reps,
        "statistic": "median",
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
    }
    out["fk_configs_per_s"] = _median_rate(lambda: robot.link_poses(q), B, reps)
    out["fk_capsules_configs_per_s"] = _median_rate(lambda: robot.capsules(q), B, reps)
    out["fk_tool_configs_per_s"] = _median_rate(lambda: robot.tool_pose(q), B, reps)
    out["fk_numpy_configs_per_s"] = _median_rate(lambda: ref.link_poses(q), B, max(1, reps // 2))
    if not args.no_torch:
        import torch

        tk = robot.torch_kinematics()
        qt = torch.as_tensor(q)
        out["fk_torch_cpu_capsules_configs_per_s"] = _median_rate(
            lambda: tk.capsules(qt), B, max(1, reps // 2)
        )

    # segment-segment distances (geometry helper's kernel)
    try:
        from hrc_ompl.geometry import segment_segment_distance_matrix
    except ImportError:  # pragma: no cover - geometry not installed
        out["segseg_pairs_per_s"] = None
    else:
        A = rng.uniform(-1.0, 1.0, (int(args.segseg_rows), 2, 3))
        H = rng.uniform(-1.0, 1.0, (int(args.segseg_cols), 2, 3))
        out["segseg_pairs"] = A.shape[0] * H.shape[0]
        out["segseg_pairs_per_s"] = _median_rate(
            lambda: segment_segment_distance_matrix(A, H), A.shape[0] * H.shape[0], reps
        )
        out["segseg_serial_pairs_per_s"] = _median_rate(
            lambda: segment_segment_distance_matrix(A, H, parallel=False),
            A.shape[0] * H.shape[0],
            reps,
        )

    # collision checks
    fast = CollisionChecker(robot)
    ref_chk = CollisionChecker(robot, backend="fcl")
    n_fcl = int(args.fcl_configs)
    qf = q[:n_fcl]
    r3 = max(1, min(reps, 3))
    out["fcl_configs"] = len(qf)
    out["fcl_checks_per_s"] = _median_rate(lambda: ref_chk.in_collision(qf), len(qf), r3)
    out["fcl_distance_per_s"] = _median_rate(lambda: ref_chk.distance(qf[:100]), len(qf[:100]), r3)
    out["collision_numba_checks_per_s"] = _median_rate(lambda: fast.in_collision(q), B, reps)
    out["collision_numba_distance_per_s"] = _median_rate(lambda: fast.distance(q), B, reps)
    out["collision_pairs"] = int(len(fast.env_pairs) + len(fast.self_pairs))
    out["collision_fraction"] = float(np.mean(fast.in_collision(q)))
    return out


def render(result: dict) -> str:
    def f(key: str, unit: str) -> str:
        v = result.get(key)
        return f"{v:>14,.0f} {unit}" if isinstance(v, int | float) else f"{'n/a':>14} {unit}"

    lines = [
        f"hrc-ompl kernels (median of {result['repeats']} calls, {result['cpu_count']} CPUs)",
        f"  FK link poses       B={result['batch']:<6} {f('fk_configs_per_s', 'configs/s')}",
        f"  FK + capsules       (numba)  {f('fk_capsules_configs_per_s', 'configs/s')}",
        f"  FK tool pose        (numba)  {f('fk_tool_configs_per_s', 'configs/s')}",
        f"  FK link poses       (numpy)  {f('fk_numpy_configs_per_s', 'configs/s')}",
        f"  FK + capsules   (torch CPU)  {f('fk_torch_cpu_capsules_configs_per_s', 'configs/s')}",
        f"  segment-segment     (numba)  {f('segseg_pairs_per_s', 'pairs/s')}",
        f"  segment-segment    (serial)  {f('segseg_serial_pairs_per_s', 'pairs/s')}",
        f"  in_collision   (python-fcl)  {f('fcl_checks_per_s', 'checks/s')}",
        f"  distance       (python-fcl)  {f('fcl_distance_per_s', 'configs/s')}",
        f"  in_collision        (numba)  {f('collision_numba_checks_per_s', 'checks/s')}",
        f"  distance            (numba)  {f('collision_numba_distance_per_s', 'configs/s')}",
    ]
    return "\n".join(lines)
