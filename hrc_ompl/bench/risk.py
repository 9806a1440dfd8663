"""Risk-field throughput: configurations/s for ``RiskField.total`` (walk-by and worst case).

Two scenes, one person, an 11-step horizon (current pose + 10 forecast steps
at 10 Hz) and the default :class:`~hrc_ompl.risk.RiskConfig`:

- **typical** -- a person walks by at 1.0 m/s along a line 1.0 m in front of
  the robot base (so 0.5-1.5 m from most of the arm's reach), perfect
  constant-velocity forecast; configurations uniform in [-π, π]^6, as a
  planner's samples are.
- **worst** -- the person is wrapped around the arm (body centred on the
  arm, every capsule within reach of every link), configurations near one
  arm pose (σ = 0.05 rad). The broad phase prunes (almost) nothing; the
  reported ``worst_configs_per_s`` is measured with it *off*, i.e. with
  nothing pruned at all, and ``worst_broad_on_configs_per_s`` with it on.

``*_configs_per_s`` include forward kinematics (``robot.capsules(q)``, what
a planner pays per call of ``total(q)``); ``*_no_fk`` time ``total`` on
precomputed capsules. Medians over ``--repeats`` runs of ``--configs``
configurations each, after a warm-up call (numba compiles once and caches);
``*_per_cpu_s`` are the same medians in CPU time (robust to a busy machine).
The numba kernel is single-threaded unless ``--parallel``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

#: Targets of the risk-field issue (configs/s, one person, 11 steps, default samples).
TARGET_TYPICAL = 200_000
TARGET_WORST = 50_000


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--configs", type=int, default=4000, help="configurations per call")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats (median)")
    parser.add_argument(
        "--backend", default="numba", choices=["numba", "numpy", "torch"], help="risk backend"
    )
    parser.add_argument(
        "--parallel", action="store_true", help="numba: split batches over numba's threads"
    )
    parser.add_argument("--seed", type=int, default=0)


def _scenes(robot, rng, n):
    from hrc_ompl.human import neutral_pose

    # typical: walk-by 1.0 m in front of the base, 1.0 m/s along +Y
    walk = np.stack([neutral_pose((1.0, -0.5 + 0.1 * i), yaw=np.pi) for i in range(11)])
    q_typ = rng.uniform(-np.pi, np.pi, (n, 6))
    # worst: body centred on the arm's capsules
    q0 = np.array([0.0, -1.2, 1.0, -1.0, -1.57, 0.0])
    caps = robot.capsules(q0)[0]
    centre = 0.5 * (caps[:, 0] + caps[:, 1]).mean(axis=0)
    wrap = np.stack([neutral_pose((centre[0] + 0.01 * i, centre[1]), yaw=np.pi) for i in range(11)])
    wrap[..., 2] += centre[2] - wrap[0, 8, 2]  # L3 at the arm's centre height
    q_worst = q0 + rng.normal(0.0, 0.05, (n, 6))
    return (walk, q_typ), (wrap, q_worst)


_CPU_RATES: dict[int, float] = {}


def _median_rate(fn, n, repeats):
    """Median wall-clock configs/s; also records the CPU-time rate under ``id(fn)``."""
    fn()  # warm-up (compilation, caches)
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    _CPU_RATES[id(fn)] = n / max(float(np.median(cpu)), 1e-9)
    return n / float(np.median(wall))


def _live_fraction(field, caps):
    """Fraction of (config, link, capsule, step) capsule pairs within d_th (not prunable)."""
    from hrc_ompl.risk._geom import segment_closest

    h = field._h
    d, _, _ = segment_closest(
        caps[:, :, None, None, 0], caps[:, :, None, None, 1], h.a[None, None], h.b[None, None]
    )
    sd = d - field._rrad[None, :, None, None] - h.r[None, None]
    return float(np.mean(sd < field.config.d_th_m))


def run(args: argparse.Namespace) -> dict:
    from hrc_ompl.risk import RiskConfig, RiskField
    from hrc_ompl.robot import UR16e

    rng = np.random.default_rng(args.seed)
    robot = UR16e()
    n, reps = args.configs, args.repeats
    (walk, q_typ), (wrap, q_worst) = _scenes(robot, rng, n)
    cfg = RiskConfig(backend=args.backend, parallel=args.parallel)
    off = RiskConfig(backend=args.backend, parallel=args.parallel, broad_phase=False)
    f_typ = RiskField(robot, walk, cfg)
    f_worst_on = RiskField(robot, wrap, cfg)
    f_worst = RiskField(robot, wrap, off)
    caps_typ, caps_worst = robot.capsules(q_typ), robot.capsules(q_worst)

    typ = lambda: f_typ.total(q_typ)  # noqa: E731
    worst = lambda: f_worst.total(q_worst)  # noqa: E731
    out = {
        "backend": args.backend,
        "n_configs": n,
        "repeats": reps,
        "horizon_steps": int(f_typ.n_steps),
        "samples_per_capsule": cfg.samples_per_capsule,
        "robot_samples": f_typ.n_samples,
        "human_capsules": int(f_typ.human_radii.shape[1]),
        "d_th_m": cfg.d_th_m,
        "includes_fk": True,
        "fk_configs_per_s": _median_rate(lambda: robot.capsules(q_typ), n, reps),
        "typical_configs_per_s": _median_rate(typ, n, reps),
        "typical_configs_per_s_no_fk": _median_rate(
            lambda: f_typ.total(capsules=caps_typ), n, reps
        ),
        "worst_configs_per_s": _median_rate(worst, n, reps),
        "worst_configs_per_s_no_fk": _median_rate(
            lambda: f_worst.total(capsules=caps_worst), n, reps
        ),
        "worst_broad_on_configs_per_s": _median_rate(lambda: f_worst_on.total(q_worst), n, reps),
        "worst_exceeds_configs_per_s": _median_rate(lambda: f_worst_on.exceeds(q_worst), n, reps),
        "typical_unsafe_fraction": float(np.mean(f_typ.total(q_typ) >= cfg.tau)),
        "typical_live_pair_fraction": _live_fraction(f_typ, caps_typ[:200]),
        "worst_live_pair_fraction": _live_fraction(f_worst, caps_worst[:200]),
    }
    if args.backend == "numba" and args.parallel:
        import numba

        out["threads"] = int(numba.get_num_threads())
    elif args.backend == "numba":
        out["threads"] = 1
    # CPU-time rates: less sensitive to other processes on a shared machine.
    out["typical_configs_per_cpu_s"] = _CPU_RATES[id(typ)]
    out["worst_configs_per_cpu_s"] = _CPU_RATES[id(worst)]
    out["typical_target"] = TARGET_TYPICAL
    out["worst_target"] = TARGET_WORST
    out["typical_target_met"] = out["typical_configs_per_s"] >= TARGET_TYPICAL
    out["worst_target_met"] = out["worst_configs_per_s"] >= TARGET_WORST
    return out


def render(r: dict) -> str:
    lines = [
        f"risk field ({r['backend']}"
        + (f", {r['threads']} threads" if "threads" in r else "")
        + f"): {r['robot_samples']} robot samples x {r['human_capsules']} human capsules"
        f" x {r['horizon_steps']} steps, d_th {r['d_th_m']} m, {r['n_configs']} configs,"
        f" median of {r['repeats']}",
        f"  forward kinematics alone     {r['fk_configs_per_s']:>12,.0f} configs/s",
        f"  typical walk-by (with FK)    {r['typical_configs_per_s']:>12,.0f} configs/s"
        f"  (target {r['typical_target']:,}; without FK {r['typical_configs_per_s_no_fk']:,.0f})",
        f"  worst, nothing pruned (FK)   {r['worst_configs_per_s']:>12,.0f} configs/s"
        f"  (target {r['worst_target']:,}; without FK {r['worst_configs_per_s_no_fk']:,.0f})",
        f"  worst, broad phase on (FK)   {r['worst_broad_on_configs_per_s']:>12,.0f} configs/s",
        f"  per CPU-second (with FK)     typical {r['typical_configs_per_cpu_s']:,.0f},"
        f" worst {r['worst_configs_per_cpu_s']:,.0f}",
        f"  worst, exceeds() early exit  {r['worst_exceeds_configs_per_s']:>12,.0f} configs/s",
        f"  capsule pairs within d_th: typical {r['typical_live_pair_fraction']:.1%},"
        f" worst {r['worst_live_pair_fraction']:.1%}",
    ]
    return "\n".join(lines)
