"""TOPP-RA timing cost and the SAPIEN twin's real-time factor and tracking error.

``hrc-ompl bench twin`` measures:

- TOPP-RA (:func:`hrc_ompl.timing.time_parameterize`, default settings) on
  seeded random 6-joint paths of 5 waypoints (0.5 rad steps per joint at
  most, sharp corners) and 50 waypoints (a 0.1 rad random walk), median and
  max wall time over ``--repeats`` paths each;
- the twin (:class:`hrc_ompl.twin.DigitalTwin`, default config) following a
  TOPP-RA trajectory through four configurations at full speed, with no
  person and with one walking person: real-time factor (simulated seconds
  per wall second inside ``step``) and the largest joint tracking error.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeats", type=int, default=10, help="TOPP-RA paths per size")
    parser.add_argument("--sim-s", type=float, default=4.0, help="simulated seconds per twin run")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timestep", type=float, default=None, help="physics step (s)")


def _toppra(rng: np.random.Generator, n: int, step: float, repeats: int) -> dict:
    from hrc_ompl.timing import time_parameterize

    time_parameterize(np.cumsum(rng.uniform(-step, step, (n, 6)), axis=0))  # warm-up (imports)
    times, durations, grids = [], [], []
    for _ in range(repeats):
        path = np.cumsum(rng.uniform(-step, step, (n, 6)), axis=0)
        t0 = time.perf_counter()
        traj = time_parameterize(path)
        times.append(time.perf_counter() - t0)
        durations.append(traj.duration_s)
        grids.append(len(traj.grid_s))
    return {
        "waypoints": n,
        "median_ms": 1e3 * float(np.median(times)),
        "max_ms": 1e3 * float(np.max(times)),
        "median_grid_points": int(np.median(grids)),
        "median_duration_s": float(np.median(durations)),
    }


def _twin_run(with_person: bool, sim_s: float, timestep: float | None) -> dict:
    from hrc_ompl.human import neutral_pose
    from hrc_ompl.timing import time_parameterize
    from hrc_ompl.twin import DigitalTwin, HumanMotion, TwinConfig

    cfg = TwinConfig() if timestep is None else TwinConfig(timestep_s=timestep)
    up = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])
    t0 = time.perf_counter()
    twin = DigitalTwin(cfg, q0=up)
    build_s = time.perf_counter() - t0
    if with_person:
        n = 41
        clip = neutral_pose((1.3, -1.5))[None] + np.linspace(0, 1, n)[:, None, None] * [0, 3.0, 0]
        twin.add_person(HumanMotion(clip, 10.0))
        twin.step()  # compile/load the ground-truth kernels outside the timing
    reach = np.array([0.0, -1.2, 1.4, -1.8, -np.pi / 2, 0.0])
    path = np.array([up, reach, up + [1.2, 0.3, -0.5, 0.8, 0.9, 1.5], up])
    traj = time_parameterize(path)
    twin.follow(traj)
    twin._wall_s = 0.0  # count only the run below
    start_steps = twin._step_count
    w0 = time.perf_counter()
    twin.run_until(twin.time_s + sim_s)
    wall = time.perf_counter() - w0
    steps = twin._step_count - start_steps
    return {
        "people": int(with_person),
        "timestep_s": cfg.timestep_s,
        "build_s": build_s,
        "sim_s": steps * cfg.timestep_s,
        "wall_s": wall,
        "real_time_factor": steps * cfg.timestep_s / wall,
        "step_us": 1e6 * wall / steps,
        "max_tracking_error_deg": float(np.rad2deg(twin.truth.max_tracking_error_rad.max())),
        "min_clearance_m": float(twin.truth.min_clearance_m),
    }


def run(args: argparse.Namespace) -> dict:
    rng = np.random.default_rng(args.seed)
    return {
        "toppra": [_toppra(rng, 5, 0.5, args.repeats), _toppra(rng, 50, 0.1, args.repeats)],
        "twin": [
            _twin_run(False, args.sim_s, args.timestep),
            _twin_run(True, args.sim_s, args.timestep),
        ],
    }


def render(result: dict) -> str:
    lines = ["TOPP-RA (time_parameterize, default settings)"]
    for r in result["toppra"]:
        lines.append(
            f"  {r['waypoints']:3d} waypoints: median {r['median_ms']:.1f} ms, "
            f"max {r['max_ms']:.1f} ms, {r['median_grid_points']} grid points, "
            f"trajectory {r['median_duration_s']:.2f} s"
        )
    lines.append("Digital twin (SAPIEN CPU physics)")
    for r in result["twin"]:
        lines.append(
            f"  {r['people']} person(s), dt={r['timestep_s']:.4f} s: real-time factor "
            f"{r['real_time_factor']:.1f} ({r['step_us']:.0f} us/step), max tracking error "
            f"{r['max_tracking_error_deg']:.2f} deg, build {r['build_s']:.2f} s"
        )
    return "\n".join(lines)
