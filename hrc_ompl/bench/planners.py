"""A-RRT* against OMPL's RRTConnect, RRTstar and BITstar on human-blocked UR16e pick-and-place.

Problems (fixed seed list): a pick pose over the task-object side of the
table and a place pose on the other side (tool pointing down, goals from
the UR16e's closed-form IK, the same IK branch at both ends), and a person
whose 1 s forecast blocks the straight joint-space motion — standing next
to the robot base, walking past the table (a snapshot of the walk), or
reaching an arm over the table. Start and goal are safe (``U < τ``); the
direct motion is not.

Every planner gets the same SimpleSetup: the UR16e joint space, the
:class:`~hrc_ompl.validity.ApfValidityChecker` (one Python call per state for
OMPL's planners) with OMPL's discrete motion validator at the package's
geometric resolution (``--motion-validator batched`` swaps in the batched
one), and the :class:`~hrc_ompl.objectives.ApfPathObjective`. Runs go through
``ompl.tools.Benchmark`` (one OMPL log per problem and planner group in
``--out``, readable by ``ompl_benchmark_statistics`` / Planner Arena). No
path simplification is applied by the benchmark: each planner's own output
is measured (A-RRT*'s smoothing is inside its time).

Every returned path is re-verified independently (1° joint steps, exact
capsule distances: collision-free, robot-human clearance > 0 and ``U < τ``
everywhere); a path that fails counts as a failure.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Problem", "add_arguments", "make_problems", "render", "run"]

logger = logging.getLogger(__name__)

PLANNERS = ("ARRTstar", "RRTConnect", "RRTstar", "BITstar")
#: Planners that stop at their first solution (run ``--runs`` times per problem).
FAST = ("ARRTstar", "RRTConnect")
KINDS = ("static_base", "walk_by", "reach")
HORIZON = 10  # forecast steps at 10 Hz


@dataclass(frozen=True)
class Problem:
    """One benchmark problem.

    Attributes
    ----------
    name : str
    kind : {"static_base", "walk_by", "reach"}
    start, goal : (6,) ndarray
        Pick and place configurations (rad).
    poses : (H+1, 15, 3) ndarray
        The person now and over the 1 s forecast (m, world frame).
    """

    name: str
    kind: str
    start: np.ndarray
    goal: np.ndarray
    poses: np.ndarray


# --------------------------------------------------------------------------- problems
def _down(p, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])  # z down, x along yaw
    T[:3, 3] = p
    return T


def _ik_pair(robot, checker, p1, p2, yaw1, yaw2):
    """Collision-free IK solutions of both poses on the same branch, closest pair."""
    a = robot.ik(_down(p1, yaw1))
    b = robot.ik(_down(p2, yaw2))
    if len(a) == 0 or len(b) == 0:
        return None
    a = a[~checker.in_collision(a)]
    b = b[~checker.in_collision(b)]
    best, best_d = None, math.inf
    for qa in a:
        for qb in b:
            d = qb - qa
            d = d - 2 * math.pi * np.round(d / (2 * math.pi))
            # same branch: shoulder, elbow and wrist signs agree
            if np.sign(qa[2]) != np.sign(qb[2]) or np.sign(qa[4]) != np.sign(qb[4]):
                continue
            dist = float(np.linalg.norm(d))
            if dist < best_d:
                best, best_d = (qa, qb), dist
    return best


def _task(kind: str, rng: np.random.Generator):
    """Pick and place positions (m) for a problem kind."""
    if kind == "static_base":
        # table front <-> a station behind the robot: the arm swings over the base
        p1 = (rng.uniform(0.4, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(0.25, 0.45))
        p2 = (rng.uniform(-0.5, -0.35), rng.uniform(-0.2, 0.2), rng.uniform(0.35, 0.55))
    else:
        # one side of the table to the other
        p1 = (rng.uniform(0.4, 0.7), rng.uniform(0.25, 0.45), rng.uniform(0.25, 0.45))
        p2 = (rng.uniform(0.4, 0.7), rng.uniform(-0.45, -0.25), rng.uniform(0.25, 0.45))
    return (p1, p2) if rng.random() < 0.5 else (p2, p1)


def _person(kind: str, rng: np.random.Generator) -> np.ndarray:
    """The person now and over the next second, ``(H+1, 15, 3)``."""
    from hrc_ompl.forecast import procedural as pr

    n = HORIZON + 1
    if kind == "static_base":
        # standing beside the robot base, facing it
        r = rng.uniform(0.8, 1.0)
        a = rng.uniform(math.radians(60), math.radians(120)) * rng.choice([-1.0, 1.0])
        pos = (r * math.cos(a), r * math.sin(a))
        clip = pr.stand(2.0, position=pos, heading_rad=math.atan2(-pos[1], -pos[0]), seed=rng)
        t = int(rng.integers(0, len(clip.positions) - n))
    elif kind == "walk_by":
        # walking past the far side of the table
        x = rng.uniform(1.15, 1.4)
        d = rng.choice([-1.0, 1.0])
        clip = pr.walk_by((x, -2.2 * d), (x, 2.2 * d), speed_mps=rng.uniform(0.8, 1.4),
                          pause_s=0.0, seed=rng)  # fmt: skip
        y = clip.positions[:, 8, 1]
        t = int(np.argmin(np.abs(y - rng.uniform(-0.6, 0.6))))
        t = min(t, len(clip.positions) - n)
    else:
        # reaching an arm over the middle of the table
        start = (rng.uniform(1.35, 1.55), rng.uniform(-0.15, 0.15))
        target = (rng.uniform(0.8, 0.95), rng.uniform(-0.1, 0.1), rng.uniform(0.35, 0.6))
        clip = pr.reach(target, start=start, hand=str(rng.choice(["left", "right"])), seed=rng)
        hand = clip.positions[:, 6:8, 0].min(axis=1)
        t = int(np.argmin(hand)) - int(rng.integers(0, 6))
        t = int(np.clip(t, 0, len(clip.positions) - n))
    return np.ascontiguousarray(clip.positions[t : t + n])


#: Start and goal must be below this fraction of τ (so that every planner,
#: planning with the same 5 % risk margin, can use them) and this far from
#: the workcell (the edge resolution's step).
ENDPOINT_RISK_FRACTION = 0.95


def make_problems(n: int, seed: int = 0, *, robot=None, checker=None, config=None) -> list[Problem]:
    """``n`` problems from a fixed seed (same seed, same problems).

    Parameters
    ----------
    n : int
        Number of problems (kinds cycle static_base, walk_by, reach).
    seed : int
        Seed of the problem generator.
    robot, checker : optional
        Default UR16e and its CollisionChecker in the default Workcell.
    config : RiskConfig, optional
        Risk settings (default τ = 20).
    """
    from hrc_ompl.planners import resolution_for
    from hrc_ompl.risk import RiskField
    from hrc_ompl.robot import UR16e
    from hrc_ompl.validity import StateEvaluator, check_segments

    robot = robot or UR16e()
    if checker is None:
        from hrc_ompl.robot import CollisionChecker, Workcell

        checker = CollisionChecker(robot, Workcell())
    res = resolution_for(robot)
    rng = np.random.default_rng(seed)
    out: list[Problem] = []
    tries = 0
    while len(out) < n:
        tries += 1
        if tries > 100 * max(n, 1):
            raise RuntimeError(f"could only build {len(out)} of {n} problems")
        kind = KINDS[len(out) % len(KINDS)]
        p1, p2 = _task(kind, rng)
        pair = _ik_pair(robot, checker, p1, p2, rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5))
        if pair is None:
            continue
        qs, qg = pair
        clear = StateEvaluator(checker, collision_margin_m=res.step_m)
        if not clear.free(np.vstack([qs, qg])).all():
            continue  # closer to the workcell than the shared clearance
        for _ in range(16):
            poses = _person(kind, rng)
            field = RiskField(robot, poses, config)
            ev = StateEvaluator(checker, field)
            free, risk = ev.evaluate(np.vstack([qs, qg]))
            if not (free.all() and (risk < ENDPOINT_RISK_FRACTION * field.tau).all()):
                continue
            chk = check_segments(ev, qs[None], qg[None], res)
            if chk.complete(0):
                continue  # the direct motion is not blocked
            out.append(Problem(f"p{len(out):03d}_{kind}", kind, qs.copy(), qg.copy(), poses))
            break
    return out


# --------------------------------------------------------------------------- running
def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``hrc-ompl bench planners``."""
    parser.add_argument("--problems", type=int, default=30, help="number of problems (30)")
    parser.add_argument("--runs", type=int, default=3,
                        help="runs per problem of ARRTstar and RRTConnect (3)")  # fmt: skip
    parser.add_argument("--anytime-runs", type=int, default=1,
                        help="runs per problem of RRTstar and BITstar (1)")  # fmt: skip
    parser.add_argument("--time-limit", type=float, default=1.0, help="seconds per run (1.0)")
    parser.add_argument("--seed", type=int, default=0, help="problem-set seed (0)")
    parser.add_argument("--planners", default=",".join(PLANNERS),
                        help=f"comma-separated subset of {','.join(PLANNERS)}")  # fmt: skip
    parser.add_argument("--motion-validator", choices=("discrete", "batched"), default="discrete",
                        help="OMPL planners' motion validator: per-state 'discrete' (default) "
                        "or the package's 'batched' one")  # fmt: skip
    parser.add_argument("--out", type=Path, default=Path("runs/bench_planners"),
                        help="OMPL logs + report folder (runs/bench_planners)")  # fmt: skip


def _percentile(x, q) -> float:
    return float(np.percentile(x, q)) if len(x) else math.nan


class _Collector:
    """Post-run hook: dense verification and metrics of every run."""

    def __init__(self, problem, ss, checker, field, robot, names: dict) -> None:
        self.names = names  # OMPL's planner name -> the name asked for (kBITstar -> BITstar)
        self.problem = problem
        self.ss = ss
        self.checker = checker
        self.field = field
        self.robot = robot
        self.rows: list[dict] = []

    def __call__(self, planner, run) -> None:
        from hrc_ompl.planners import ARRTstar
        from hrc_ompl.spaces import path_length, unwrap_path
        from hrc_ompl.validity import verify_path

        # (this wheel hands the hook a copy of the run's properties, so nothing
        # can be added to OMPL's log from here: the extra figures go to runs.json)
        name = self.names.get(planner.getName(), planner.getName())
        props = run.to_dict()
        status = int(float(props.get("status ENUM", "0")))
        exact = status == 6  # EXACT_SOLUTION
        row = {
            "problem": self.problem.name,
            "kind": self.problem.kind,
            "planner": name,
            "time_s": float(props.get("time REAL", "nan")),
            "status": status,
            "solved": False,
            "verified": False,
            "reason": "",
            "length_rad": math.nan,
            "min_clearance_m": math.nan,
            "nodes_explored": 0,
            "nodes_used": 0,
        }
        if exact and self.ss.haveExactSolutionPath():
            space = self.ss.getStateSpace()
            q = space.to_array(self.ss.getSolutionPath().getStates())
            path, _ = unwrap_path(q, space.periodic, start=self.problem.start)
            chk = verify_path(path, self.checker, self.field, lower=self.robot.lower,
                              upper=self.robot.upper)  # fmt: skip
            row.update(
                solved=True,
                verified=chk.ok,
                reason=chk.reason,
                length_rad=path_length(path, space.periodic),
                min_clearance_m=chk.min_clearance_m,
                nodes_used=len(q),
            )
        if isinstance(planner, ARRTstar) and planner.last_result is not None:
            row["nodes_explored"] = planner.nodes_explored
            row["nodes_used"] = planner.nodes_used if row["solved"] else 0
        else:
            row["nodes_explored"] = int(float(props.get("graph states INTEGER", "0")))
        self.rows.append(row)


def _benchmark_problem(problem, names, runs, args, robot, checker, out_dir, group) -> list[dict]:
    from ompl import tools as ot

    from hrc_ompl.planners import (
        ARRTstar,
        ARRTstarConfig,
        make_planner,
        make_simple_setup,
        resolution_for,
    )
    from hrc_ompl.risk import RiskField
    from hrc_ompl.spaces import ompl_logging

    field = RiskField(robot, problem.poses)
    # every planner plans with the same 5 % risk margin and workcell clearance
    ss = make_simple_setup(problem.start, problem.goal, field, checker, planner=None,
                           motion_validator=args.motion_validator,
                           tau=ENDPOINT_RISK_FRACTION * field.tau,
                           collision_margin_m=resolution_for(robot).step_m)  # fmt: skip
    si = ss.getSpaceInformation()
    bench = ot.Benchmark(ss, f"{problem.name}_{group}")
    bench.addExperimentParameter("problem_kind", "STRING", problem.kind)
    bench.addExperimentParameter("motion_validator", "STRING", args.motion_validator)
    planners, ompl_names = [], {}
    for name in names:
        p = make_planner(name, si, ARRTstarConfig(risk_margin=0.0))  # margin already in tau
        planners.append(p)
        ompl_names[p.getName()] = name
        bench.addPlanner(p)
    counter = {"run": 0}

    collector = _Collector(problem, ss, checker, field, robot, ompl_names)

    def pre(planner):
        if isinstance(planner, ARRTstar):
            planner.setSeed(1000 * args.seed + counter["run"])
        counter["run"] += 1

    bench.setPreRunEvent(pre)
    bench.setPostRunEvent(collector)
    req = ot.Request(float(args.time_limit), 4096.0, int(runs), 0.05, False, False, False)
    bench.benchmark(req)
    bench.saveResultsToFile(str(out_dir / f"{problem.name}_{group}.log"))
    ompl_logging.pump()
    rows = collector.rows
    # release every OMPL object now (no nanobind leak report at exit)
    bench.setPreRunEvent(lambda p: None)
    bench.setPostRunEvent(lambda p, r: None)
    del bench, planners, ss, si, pre
    gc.collect()
    return rows


def _summary(rows: list[dict], names) -> dict:
    out = {}
    for name in names:
        r = [x for x in rows if x["planner"] == name]
        if not r:
            continue
        t = np.array([x["time_s"] for x in r])
        ok = [x for x in r if x["verified"]]
        solved = [x for x in r if x["solved"]]
        out[name] = {
            "runs": len(r),
            "success_rate": len(ok) / len(r),
            "solved_rate": len(solved) / len(r),
            "failed_dense_check": sum(1 for x in solved if not x["verified"]),
            "time_p50_s": _percentile(t, 50),
            "time_p95_s": _percentile(t, 95),
            "time_mean_s": float(t.mean()),
            "path_length_mean": float(np.mean([x["length_rad"] for x in ok])) if ok else math.nan,
            "min_clearance_m": float(min(x["min_clearance_m"] for x in ok)) if ok else math.nan,
            "mean_min_clearance_m": (
                float(np.mean([x["min_clearance_m"] for x in ok])) if ok else math.nan
            ),
            "nodes_explored_mean": float(np.mean([x["nodes_explored"] for x in r])),
            "nodes_used_mean": float(np.mean([x["nodes_used"] for x in ok])) if ok else math.nan,
        }
    # path length relative to the best planner on each problem (both verified)
    best = {}
    for x in rows:
        if x["verified"]:
            best[x["problem"]] = min(best.get(x["problem"], math.inf), x["length_rad"])
    for name, s in out.items():
        mine = [x for x in rows if x["planner"] == name and x["verified"]]
        ratios = [x["length_rad"] / best[x["problem"]] for x in mine if best[x["problem"]] > 0]
        s["length_vs_best_mean"] = float(np.mean(ratios)) if ratios else math.nan
    if "ARRTstar" in out and "RRTConnect" in out:
        a, b = out["ARRTstar"]["time_p50_s"], out["RRTConnect"]["time_p50_s"]
        out["ARRTstar"]["speedup_p50_vs_RRTConnect"] = b / a if a > 0 else math.nan
    return out


def run(args: argparse.Namespace) -> dict:
    """Build the problems, run every planner through ``ompl.tools.Benchmark``, summarise."""
    from hrc_ompl.robot import CollisionChecker, UR16e, Workcell

    names = [x.strip() for x in args.planners.split(",") if x.strip()]
    bad = [x for x in names if x not in PLANNERS]
    if bad:
        raise SystemExit(f"unknown planner(s) {bad}; choose from {PLANNERS}")
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if "BITstar" in names:
        from hrc_ompl.spaces import ompl_logging

        # BITstar.getPlannerData (Benchmark calls it) keeps each problem's
        # SpaceInformation alive inside OMPL: no nanobind leak report at exit
        ompl_logging.silence_exit_leak_report()
    robot = UR16e()
    checker = CollisionChecker(robot, Workcell())
    t0 = time.perf_counter()
    problems = make_problems(int(args.problems), int(args.seed), robot=robot, checker=checker)
    t_build = time.perf_counter() - t0
    fast = [x for x in names if x in FAST]
    slow = [x for x in names if x not in FAST]
    rows: list[dict] = []
    for k, prob in enumerate(problems):
        if fast:
            rows += _benchmark_problem(prob, fast, args.runs, args, robot, checker, out_dir, "fast")
        if slow:
            rows += _benchmark_problem(prob, slow, args.anytime_runs, args, robot, checker,
                                       out_dir, "anytime")  # fmt: skip
        logger.info("problem %d/%d done", k + 1, len(problems))
    summary = _summary(rows, names)
    result = {name: summary[name] for name in names if name in summary}
    meta = {
        "problems": len(problems),
        "kinds": {k: sum(p.kind == k for p in problems) for k in KINDS},
        "time_limit_s": float(args.time_limit),
        "runs": int(args.runs),
        "anytime_runs": int(args.anytime_runs),
        "seed": int(args.seed),
        "motion_validator": args.motion_validator,
        "problem_build_s": t_build,
        "out": str(out_dir),
    }
    (out_dir / "runs.json").write_text(json.dumps(rows, indent=1))
    full = dict(result)
    full["_meta"] = meta
    (out_dir / "summary.json").write_text(json.dumps(full, indent=1, sort_keys=True))
    (out_dir / "report.md").write_text(render(full))
    return full


def render(result: dict) -> str:
    """Markdown table of the summary."""
    meta = result.get("_meta", {})
    lines = [
        f"Planner benchmark: {meta.get('problems', '?')} problems {meta.get('kinds', '')}, "
        f"{meta.get('time_limit_s', '?')} s limit, motion validator "
        f"{meta.get('motion_validator', '?')}, seed {meta.get('seed', '?')}",
        "",
        "| planner | runs | success | time p50 (ms) | time p95 (ms) | path length (rad) | "
        "length / best | min clearance (m) | nodes explored | nodes used |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, s in result.items():
        if name.startswith("_"):
            continue
        lines.append(
            f"| {name} | {s['runs']} | {100 * s['success_rate']:.1f} % | "
            f"{1e3 * s['time_p50_s']:.1f} | {1e3 * s['time_p95_s']:.1f} | "
            f"{s['path_length_mean']:.3f} | {s['length_vs_best_mean']:.3f} | "
            f"{s['min_clearance_m']:.3f} | {s['nodes_explored_mean']:.0f} | "
            f"{s['nodes_used_mean']:.1f} |"
        )
    if "ARRTstar" in result and "speedup_p50_vs_RRTConnect" in result["ARRTstar"]:
        lines += ["", f"ARRTstar median speed-up over RRTConnect: "
                  f"{result['ARRTstar']['speedup_p50_vs_RRTConnect']:.1f}x"]  # fmt: skip
    failed = {n: s["failed_dense_check"] for n, s in result.items()
              if not n.startswith("_") and s.get("failed_dense_check")}  # fmt: skip
    if failed:
        lines += ["", f"Paths that failed the dense re-check (counted as failures): {failed}"]
    lines += ["", f"OMPL logs and report: {meta.get('out', '')}"]
    return "\n".join(lines)
