"""Risk-field throughput: configurations/s for ``RiskField.total`` (walk-by and worst case).

Two scenes, one person, an 11-step horizon (current pose + 10 forecast steps
at 10 Hz) and the default :class:`~hrc_ompl.risk.RiskConfig` (98 robot
surface samples x 15 human capsules):

- **typical** -- a person walks by at 1.0 m/s along a line 1.0 m in front of
  the robot base (so 0.5-1.5 m from most of the arm's reach), perfect
  constant-velocity forecast; configurations uniform in [-π, π]^6, as a
  planner's samples are.
- **worst** -- the person is wrapped around the arm (body centred on the
  arm, every capsule within reach of every link), configurations near one
  arm pose (σ = 0.05 rad). The broad phase prunes (almost) nothing; the
  reported ``worst_configs_per_s`` is measured with it *off*, i.e. with
  nothing pruned at all (every one of the 16 170 sample/capsule/step
  distances of every configuration), ``worst_broad_on_configs_per_s`` with
  the default culling on.

``*_configs_per_s`` include forward kinematics (``robot.capsules(q)``, what
a planner pays per call of ``total(q)``); ``*_no_fk`` time ``total`` on
precomputed capsules. Medians over ``--repeats`` runs of ``--configs``
configurations each, after a warm-up call (numba compiles once and caches).
The default configuration runs batches of >= 512 configurations on numba's
threads (``RiskConfig.parallel``); ``*_serial`` rows force one thread.
``*_per_cpu_s`` are the same medians in CPU time of this process (robust to
other processes on a busy machine; with threads it also counts their
waiting, so it understates the threaded kernel). ``v1_*`` re-run the first
numba kernel (``backend="numba_v1"``, single-threaded as it shipped) in the
same run; ``speedup_*`` compare the current default with it and
``speedup_serial_*`` the current kernel on one thread with it.
``small_batch_us`` is the cost of one ``total(q)`` call (with FK) for the
batch sizes a planner uses.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

#: Targets of the risk-field issue (configs/s, one person, 11 steps, default samples).
TARGET_TYPICAL = 200_000
TARGET_WORST = 50_000
#: Batch sizes of the per-call timing (a planner calls with 10-200).
SMALL_BATCHES = (1, 10, 100)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--configs", type=int, default=4000, help="configurations per call")
    parser.add_argument("--repeats", type=int, default=7, help="timed repeats (median)")
    parser.add_argument(
        "--backend",
        default="numba",
        choices=["numba", "numba_v1", "numpy", "torch"],
        help="risk backend",
    )
    parser.add_argument(
        "--threads",
        choices=["auto", "on", "off"],
        default="auto",
        help="numba: RiskConfig.parallel None / True / False (default auto)",
    )
    parser.add_argument(
        "--no-baseline", action="store_true", help="skip the numba_v1 side-by-side run"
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


def _rates(fn, n, repeats):
    """Median ``(wall, cpu)`` configs/s of ``fn()`` (``n`` configs per call), after a warm-up."""
    fn()  # warm-up (compilation, caches)
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return n / float(np.median(wall)), n / max(float(np.median(cpu)), 1e-9)


def _call_us(fn, repeats):
    """Median wall-clock microseconds per call of ``fn()``."""
    fn()
    n_inner = 20
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n_inner):
            fn()
        t.append((time.perf_counter() - t0) / n_inner)
    return 1e6 * float(np.median(t))


def _live_fraction(field, caps):
    """Fraction of (config, link, capsule, step) capsule pairs within d_th (not prunable)."""
    from hrc_ompl.risk._geom import segment_closest

    h = field._h
    d, _, _ = segment_closest(
        caps[:, :, None, None, 0], caps[:, :, None, None, 1], h.a[None, None], h.b[None, None]
    )
    sd = d - field._rrad[None, :, None, None] - h.r[None, None]
    return float(np.mean(sd < field.config.d_th_m))


def _measure(robot, scenes, cfg_kw, n, reps, prefix, out):
    """Time one configuration on both scenes into ``out`` (keys start with ``prefix``)."""
    from hrc_ompl.risk import RiskConfig, RiskField

    (walk, q_typ), (wrap, q_worst) = scenes
    f_typ = RiskField(robot, walk, RiskConfig(**cfg_kw))
    f_worst = RiskField(robot, wrap, RiskConfig(broad_phase=False, **cfg_kw))
    caps_typ, caps_worst = robot.capsules(q_typ), robot.capsules(q_worst)
    rows = {
        "typical_configs_per_s": lambda: f_typ.total(q_typ),
        "typical_configs_per_s_no_fk": lambda: f_typ.total(capsules=caps_typ),
        "worst_configs_per_s": lambda: f_worst.total(q_worst),
        "worst_configs_per_s_no_fk": lambda: f_worst.total(capsules=caps_worst),
    }
    for key, fn in rows.items():
        wall, cpu = _rates(fn, n, reps)
        out[prefix + key] = wall
        out[prefix + key.replace("configs_per_s", "configs_per_cpu_s")] = cpu
    return f_typ, f_worst


def run(args: argparse.Namespace) -> dict:
    from hrc_ompl.risk import RiskConfig, RiskField
    from hrc_ompl.robot import UR16e

    rng = np.random.default_rng(args.seed)
    robot = UR16e()
    n, reps = args.configs, args.repeats
    scenes = _scenes(robot, rng, n)
    (walk, q_typ), (wrap, q_worst) = scenes
    parallel = {"auto": None, "on": True, "off": False}[args.threads]
    cfg = RiskConfig(backend=args.backend, parallel=parallel)
    out: dict = {
        "backend": args.backend,
        "threads_setting": args.threads,
        "n_configs": n,
        "repeats": reps,
        "horizon_steps": 11,
        "samples_per_capsule": cfg.samples_per_capsule,
        "d_th_m": cfg.d_th_m,
        "includes_fk": True,
    }
    out["fk_configs_per_s"] = _rates(lambda: robot.capsules(q_typ), n, reps)[0]
    kw = {"backend": args.backend, "parallel": parallel}
    f_typ, f_worst = _measure(robot, scenes, kw, n, reps, "", out)
    out["robot_samples"] = f_typ.n_samples
    out["human_capsules"] = int(f_typ.human_radii.shape[1])
    f_on = RiskField(robot, wrap, cfg)
    out["worst_broad_on_configs_per_s"] = _rates(lambda: f_on.total(q_worst), n, reps)[0]
    out["worst_exceeds_configs_per_s"] = _rates(lambda: f_on.exceeds(q_worst), n, reps)[0]
    if args.backend == "numba":
        import numba

        from hrc_ompl.risk import _numba

        out["threads"] = int(numba.get_num_threads()) if _numba.use_threads(parallel, n) else 1
        if out["threads"] > 1:
            _measure(robot, scenes, {"parallel": False}, n, reps, "serial_", out)
        if not args.no_baseline:
            _measure(robot, scenes, {"backend": "numba_v1", "parallel": False}, n, reps, "v1_", out)
            pre = "serial_" if "serial_typical_configs_per_s" in out else ""
            for key in ("typical_configs_per_s", "worst_configs_per_s"):
                for sfx in ("", "_no_fk"):
                    for k in (key + sfx, (key + sfx).replace("configs_per_s", "configs_per_cpu_s")):
                        out[f"speedup_{k}"] = out[k] / out[f"v1_{k}"]
                        out[f"speedup_serial_{k}"] = out[pre + k] / out[f"v1_{k}"]
        small = {}
        v1 = RiskField(robot, walk, RiskConfig(backend="numba_v1"))
        for b in SMALL_BATCHES:
            qb = q_typ[:b]
            small[str(b)] = {
                "current": _call_us(lambda qb=qb: f_typ.total(qb), reps),
                "v1": _call_us(lambda qb=qb: v1.total(qb), reps),
                "fk_only": _call_us(lambda qb=qb: robot.capsules(qb), reps),
            }
        out["small_batch_us"] = small
    out["typical_unsafe_fraction"] = float(np.mean(f_typ.total(q_typ) >= cfg.tau))
    out["typical_live_pair_fraction"] = _live_fraction(f_typ, robot.capsules(q_typ[:200]))
    out["worst_live_pair_fraction"] = _live_fraction(f_worst, robot.capsules(q_worst[:200]))
    out["typical_target"] = TARGET_TYPICAL
    out["worst_target"] = TARGET_WORST
    out["typical_target_met"] = out["typical_configs_per_s"] >= TARGET_TYPICAL
    out["worst_target_met"] = out["worst_configs_per_s"] >= TARGET_WORST
    return out


def _row(r: dict, label: str, key: str, target: int | None = None) -> list[str]:
    line = (
        f"  {label:<30}{r[key]:>10,.0f} /s wall {r[key.replace('per_s', 'per_cpu_s')]:>10,.0f}"
        f" /CPU-s   no FK {r[key + '_no_fk']:>9,.0f} /s"
    )
    if target is not None:
        line += f"   (target {target:,})"
    return [line]


def render(r: dict) -> str:
    lines = [
        f"risk field ({r['backend']}, threads {r.get('threads', 1)}): {r['robot_samples']} robot"
        f" samples x {r['human_capsules']} human capsules x {r['horizon_steps']} steps,"
        f" d_th {r['d_th_m']} m, {r['n_configs']} configs, median of {r['repeats']}",
        f"  forward kinematics alone      {r['fk_configs_per_s']:>10,.0f} /s",
    ]
    lines += _row(r, "typical walk-by (with FK)", "typical_configs_per_s", r["typical_target"])
    lines += _row(r, "worst, nothing pruned (FK)", "worst_configs_per_s", r["worst_target"])
    if "serial_typical_configs_per_s" in r:
        lines += _row(r, "typical, one thread", "serial_typical_configs_per_s")
        lines += _row(r, "worst, one thread", "serial_worst_configs_per_s")
    lines.append(f"  worst, culling on (FK)        {r['worst_broad_on_configs_per_s']:>10,.0f} /s")
    lines.append(f"  worst, exceeds() early exit   {r['worst_exceeds_configs_per_s']:>10,.0f} /s")
    if "v1_typical_configs_per_s" in r:
        lines += _row(r, "first kernel (v1): typical", "v1_typical_configs_per_s")
        lines += _row(r, "first kernel (v1): worst", "v1_worst_configs_per_s")
        for pre, label in (("", "default"), ("serial_", "one thread")):
            lines.append(
                f"  speed-up vs v1, {label + ' (FK)':<16}typical"
                f" {r[f'speedup_{pre}typical_configs_per_s']:.2f}x wall,"
                f" {r[f'speedup_{pre}typical_configs_per_cpu_s']:.2f}x CPU;"
                f" worst {r[f'speedup_{pre}worst_configs_per_s']:.2f}x wall,"
                f" {r[f'speedup_{pre}worst_configs_per_cpu_s']:.2f}x CPU"
            )
    if "small_batch_us" in r:
        parts = [
            f"B={b}: {v['current']:,.0f} (v1 {v['v1']:,.0f}, FK {v['fk_only']:,.0f})"
            for b, v in r["small_batch_us"].items()
        ]
        lines.append("  one total() call, µs          " + "; ".join(parts))
    lines.append(
        f"  capsule pairs within d_th: typical {r['typical_live_pair_fraction']:.1%},"
        f" worst {r['worst_live_pair_fraction']:.1%}"
    )
    return "\n".join(lines)
