"""The campaign report: ``summary.json``, ``report.md`` and PNG figures from ``trials.csv``.

:func:`load_rows` reads the finished trials (latest ``ok`` row per trial id);
:func:`summarize` aggregates them per method and scenario (and per fault set
and sensitivity point); :func:`write_report` writes

- ``summary.json``: ``results[method][scenario]`` (and ``"all"``) with
  ``trials``, ``contact_rate``, ``min_clearance_m`` (minimum over trials),
  ``plan_latency_p95_s`` (pooled over every planner call),
  ``pred_to_act_p95_s`` (maximum over trials of the per-trial p95, an upper
  bound on the pooled p95), ``task_time_overhead`` (mean over completed
  trials), and more; ``faults[method][fault]``; ``sweep``; ``intrusions``;
- ``report.md``: the paper's two tables (planning time per method; the
  performance metrics), extended with contact rate and task-time overhead,
  the baseline comparison, per-scenario breakdowns, person-initiated
  intrusions, faults and sensitivity;
- ``clearance_by_method.png``, ``plan_latency_hist.png``,
  ``apf_timeline.png`` (a representative trial, replans marked),
  ``sensitivity.png`` (with ``--sweep``) and ``faults.png`` (with ``--faults``).

Trials in which the person closed the distance at every clearance breach
(the arm's own motion never brought it closer to the person at a breach
step, except while finishing a stop that was issued before the breach
began: the person walked into its stopping envelope; see
:func:`hrc_ompl.campaign.runner.breach_attribution`) are person-initiated
intrusions: reported separately and excluded from the clearance target,
never dropped.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from hrc_ompl.campaign.methods import METHOD_LABELS, METHOD_ORDER

logger = logging.getLogger(__name__)

__all__ = ["SUMMARY_KEYS", "load_rows", "summarize", "write_report"]

#: Keys every ``summary.json`` method/scenario entry has (the issue's contract first).
SUMMARY_KEYS: tuple[str, ...] = (
    "trials",
    "contact_rate",
    "min_clearance_m",
    "plan_latency_p95_s",
    "pred_to_act_p95_s",
    "task_time_overhead",
)

_BOOL = (
    "completed",
    "contact",
    "person_intrusion",
    "person_intrusion_state_rule",
    "clearance_ok",
    "missed_hazard",
    "contact_while_moving",
    "intervened",
    "fault_detected",
)


#: Columns kept as text (everything else is numeric or boolean).
_TEXT = frozenset(
    {
        "trial_id",
        "status",
        "error",
        "group",
        "scenario",
        "scenario_hash",
        "method",
        "fault",
        "plant",
        "latency_mode",
        "contact_links",
        "faults_injected",
        "breach_states",
        "params",
    }
)


def load_rows(out_dir: str | Path):
    """Finished trials of ``out_dir/trials.csv`` as a DataFrame (latest ok row per trial id)."""
    import pandas as pd

    p = Path(out_dir) / "trials.csv"
    if not p.exists() or p.stat().st_size == 0:
        return pd.DataFrame()
    # Everything as text first: a fault set is literally called "nan".
    df = pd.read_csv(p, dtype=str, keep_default_na=False)
    df = df.drop_duplicates("trial_id", keep="last").reset_index(drop=True)
    for c in df.columns:
        if c in _BOOL:
            df[c] = df[c].map(lambda v: str(v).strip() == "True").astype(bool)
        elif c not in _TEXT:
            df[c] = pd.to_numeric(df[c], errors="coerce")
    return df


def _f(v: Any) -> float | None:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _details(out_dir: Path, trial_ids) -> dict[str, dict]:
    from hrc_ompl.campaign.runner import file_stem

    out = {}
    for tid in trial_ids:
        p = out_dir / "trials" / f"{file_stem(tid)}.json"
        if p.exists():
            try:
                out[tid] = json.loads(p.read_text())
            except json.JSONDecodeError:
                logger.warning("unreadable detail file %s", p)
    return out


def _stats(df, details: dict[str, dict]) -> dict:
    """Aggregate one group of trial rows."""
    n = len(df)
    if n == 0:
        return {k: None for k in SUMMARY_KEYS} | {"trials": 0}
    lat = []
    for tid in df["trial_id"]:
        d = details.get(tid)
        if d:
            lat.extend(x for x in d.get("plan_latencies_s", []) if x is not None)
    completed = df["completed"].astype(bool)
    overhead = df.loc[completed, "task_time_overhead"].astype(float)
    intr = df["person_intrusion"].astype(bool)
    cl = df["min_clearance_m"].astype(float)
    cl_ok = cl[~intr]
    p2a = df["pred_to_act_p95_s"].astype(float)
    ticks = df["ticks"].astype(float).sum()
    misses = df["tick_misses"].astype(float).sum()
    return {
        "trials": int(n),
        "contact_rate": float(df["contact"].astype(bool).mean()),
        "min_clearance_m": _f(cl.min()),
        "plan_latency_p95_s": _f(np.percentile(lat, 95)) if lat else None,
        "pred_to_act_p95_s": _f(p2a.max()),
        "task_time_overhead": _f(overhead.mean()) if len(overhead) else None,
        "contacts": int(df["contact"].astype(bool).sum()),
        "completed_rate": float(completed.mean()),
        "min_clearance_excl_intrusions_m": _f(cl_ok.min()) if len(cl_ok) else None,
        "median_min_clearance_m": _f(cl.median()),
        "intrusion_trials": int(intr.sum()),
        "intrusion_trials_state_rule": int(_col(df, "person_intrusion_state_rule").sum()),
        "missed_hazards": int(df["missed_hazard"].astype(bool).sum()),
        "clearance_target_met": bool((~df["missed_hazard"].astype(bool)).all()),
        "plan_calls": int(df["plan_calls"].astype(float).sum()),
        "plan_latency_p50_s": _f(np.percentile(lat, 50)) if lat else None,
        "plan_latency_max_s": _f(max(lat)) if lat else None,
        "plan_wall_p95_s": _f(df["plan_wall_p95_s"].astype(float).max()),
        "pred_to_act_p95_median_s": _f(p2a.median()),
        "replans_mean": _f(df["replans"].astype(float).mean()),
        "replans_committed_mean": _f(df["replans_committed"].astype(float).mean()),
        "nodes_explored_mean": _f(df["nodes_explored_mean"].astype(float).mean()),
        "nodes_used_mean": _f(df["nodes_used_mean"].astype(float).mean()),
        "loop_rate_hz": _f(df["loop_rate_hz"].astype(float).mean()),
        "tick_miss_rate": _f(misses / ticks) if ticks else None,
        "task_time_s_mean": _f(df.loc[completed, "task_time_s"].astype(float).mean()),
        "hold_time_s_mean": _f(df["hold_time_s"].astype(float).mean()),
        "protective_stops_mean": _f(df["protective_stops"].astype(float).mean()),
        **{
            f"{c}_mean": _f(df[c].astype(float).mean()) if c in df else None
            for c in ("retreats", "goal_unsafe_waits", "clearance_triggers")
        },
        "intervention_rate": float(df["intervened"].astype(bool).mean()),
        "ssm_margin_min_m": _f(df["ssm_margin_min_m"].astype(float).min()),
        "wall_time_s_mean": _f(df["wall_time_s"].astype(float).mean()),
    }


def _fault_stats(df, details) -> dict:
    s = _stats(df, details)
    rec = df["time_to_recover_s"].astype(float)
    s.update(
        fault_holds_mean=_f(df["fault_holds"].astype(float).mean()),
        fault_hold_s_mean=_f(df["fault_hold_s"].astype(float).mean())
        if "fault_hold_s" in df
        else None,
        faults_detected_mean=_f(df["faults_detected"].astype(float).mean()),
        fault_detected_rate=float(df["fault_detected"].astype(bool).mean()),
        time_to_recover_median_s=_f(rec.median()),
        time_to_recover_max_s=_f(rec.max()),
        not_recovered=int(rec.isna().sum()),
    )
    return s


def _order(methods) -> list[str]:
    known = [m for m in METHOD_ORDER if m in set(methods)]
    return known + sorted(set(methods) - set(known))


def summarize(df, out_dir: str | Path, *, tau: float, d_th_m: float) -> dict:
    """The ``summary.json`` content of a campaign's rows (see the module docstring)."""
    out_dir = Path(out_dir)
    if df.empty:
        return {
            "meta": {"trials": 0},
            "results": {},
            "faults": {},
            "sweep": {},
            "intrusions": [],
            "intrusions_reclassified": [],
        }
    ok = df[df["status"] == "ok"]
    details = _details(out_dir, ok["trial_id"])
    base = ok[
        (ok["fault"] == "none")
        & np.isclose(ok["tau"].astype(float), tau)
        & np.isclose(ok["d_th_m"].astype(float), d_th_m)
    ]
    results: dict[str, dict] = {}
    for m in _order(base["method"].unique()):
        dm = base[base["method"] == m]
        results[m] = {
            sc: _stats(dm[dm["scenario"] == sc], details) for sc in sorted(dm["scenario"].unique())
        }
        results[m]["all"] = _stats(dm, details)
    faults: dict[str, dict] = {}
    fdf = ok[
        np.isclose(ok["tau"].astype(float), tau) & np.isclose(ok["d_th_m"].astype(float), d_th_m)
    ]
    if (fdf["fault"] != "none").any():
        from hrc_ompl.campaign.faults import FAULT_SETS

        for m in _order(fdf.loc[fdf["fault"] != "none", "method"].unique()):
            dm = fdf[fdf["method"] == m]
            names = ["none", *[f for f in FAULT_SETS if f in set(dm["fault"])]]
            faults[m] = {
                f: _fault_stats(dm[dm["fault"] == f], details)
                for f in names
                if (dm["fault"] == f).any()
            }
            ref = dm[dm["fault"] == "none"]
            ref_missed = {
                (sc, sd)
                for sc, sd, mh in zip(
                    ref["scenario"], ref["seed"], ref["missed_hazard"], strict=True
                )
                if mh
            }
            ref_keys = set(zip(ref["scenario"], ref["seed"], strict=True))
            for f, st in faults[m].items():
                df_f = dm[dm["fault"] == f]
                keys = list(zip(df_f["scenario"], df_f["seed"], df_f["missed_hazard"], strict=True))
                # missed with the fault, on a seed whose fault-free reference trial did not miss
                st["missed_hazards_new"] = sum(
                    1
                    for sc, sd, mh in keys
                    if mh and (sc, sd) in ref_keys and (sc, sd) not in ref_missed
                )
                st["reference_trials"] = sum(1 for sc, sd, _ in keys if (sc, sd) in ref_keys)
    sweep: dict[str, dict] = {"tau": {}, "d_th_m": {}}
    nf = ok[ok["fault"] == "none"]
    for m in _order(nf["method"].unique()):
        dm = nf[nf["method"] == m]
        at_d = dm[np.isclose(dm["d_th_m"].astype(float), d_th_m)]
        at_t = dm[np.isclose(dm["tau"].astype(float), tau)]
        taus = sorted(at_d["tau"].astype(float).unique())
        dths = sorted(at_t["d_th_m"].astype(float).unique())
        if len(taus) > 1:
            sweep["tau"][m] = [
                {"tau": t, **_stats(at_d[np.isclose(at_d["tau"].astype(float), t)], details)}
                for t in taus
            ]
        if len(dths) > 1:
            sweep["d_th_m"][m] = [
                {"d_th_m": d, **_stats(at_t[np.isclose(at_t["d_th_m"].astype(float), d)], details)}
                for d in dths
            ]
    intr = ok[ok["person_intrusion"].astype(bool)]
    intrusions = [_intrusion_entry(r) for r in intr.itertuples()]
    # the earlier, state-based rule's intrusions that the arm-motion rule puts on the arm
    moved = ok[_col(ok, "person_intrusion_state_rule") & ~ok["person_intrusion"].astype(bool)]
    reclassified = [_intrusion_entry(r) for r in moved.itertuples()]
    errors = df[df["status"] != "ok"]
    meta = {
        "trials": int(len(ok)),
        "errors": int(len(errors)),
        "tau": tau,
        "d_th_m": d_th_m,
        "scenarios": sorted(ok["scenario"].unique().tolist()),
        "methods": _order(ok["method"].unique()),
        "plants": sorted(ok["plant"].unique().tolist()),
        "latency_modes": sorted(ok["latency_mode"].unique().tolist()),
        "clearance_target_m": _f(ok["clearance_target_m"].astype(float).max()),
    }
    return {
        "meta": meta,
        "results": results,
        "faults": faults,
        "sweep": sweep,
        "intrusions": intrusions,
        "intrusions_reclassified": reclassified,
    }


def _col(df, name: str):
    """Boolean column ``name`` of ``df`` (all False when an older CSV lacks it)."""
    import pandas as pd

    if name in df.columns:
        return df[name].astype(bool)
    return pd.Series(False, index=df.index)


def _intrusion_entry(r: Any) -> dict:
    """One trial of the intrusion tables (a row of ``itertuples``)."""
    return {
        "trial_id": r.trial_id,
        "scenario": r.scenario,
        "method": r.method,
        "fault": r.fault,
        "seed": int(r.seed),
        "min_clearance_m": _f(r.min_clearance_m),
        "breach_s": _f(r.breach_s),
        "breach_states": str(getattr(r, "breach_states", "") or ""),
        "arm_closing_max_mps": _f(getattr(r, "breach_arm_closing_max_mps", None)),
        "person_approach_max_mps": _f(getattr(r, "breach_person_approach_max_mps", None)),
        "contact": bool(r.contact),
    }


def _intrusion_table(entries: list[dict]) -> str:
    return _table(
        ["scenario", "method", "fault", "seed", "min clearance", "state during breach",
         "arm closing max", "person approach max", "breach", "contact"],
        [
            [
                i["scenario"],
                i["method"],
                i["fault"],
                str(i["seed"]),
                _fmt(i["min_clearance_m"], " mm", 1e3),
                i.get("breach_states") or "n/a",
                _fmt(i.get("arm_closing_max_mps"), " mm/s", 1e3),
                _fmt(i.get("person_approach_max_mps"), " mm/s", 1e3),
                _fmt(i["breach_s"], " s"),
                "yes" if i["contact"] else "no",
            ]
            for i in entries
        ],
    )  # fmt: skip


# ------------------------------------------------------------------ markdown


def _fmt(v: Any, unit: str = "", scale: float = 1.0, digits: int = 3) -> str:
    x = _f(v)
    if x is None:
        return "n/a"
    return f"{x * scale:.{digits}g}{unit}"


def _pct(v: Any) -> str:
    x = _f(v)
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _planning_table(res: dict[str, dict], key: str = "all") -> str:
    rows = []
    for m, by in res.items():
        s = by.get(key)
        if not s or not s["trials"]:
            continue
        rows.append(
            [
                f"{m}",
                str(s["plan_calls"]),
                _fmt(s["plan_latency_p50_s"], " ms", 1e3),
                _fmt(s["plan_latency_p95_s"], " ms", 1e3),
                _fmt(s["plan_latency_max_s"], " ms", 1e3),
                _fmt(s["plan_wall_p95_s"], " ms", 1e3),
                _fmt(s["replans_committed_mean"]),
            ]
        )
    return _table(
        [
            "method",
            "planner calls",
            "latency p50",
            "latency p95",
            "latency max",
            "wall p95 (worst trial)",
            "committed replans / trial",
        ],
        rows,
    )


def _performance_table(res: dict[str, dict], key: str = "all") -> str:
    rows = []
    for m, by in res.items():
        s = by.get(key)
        if not s or not s["trials"]:
            continue
        rows.append(
            [
                m,
                str(s["trials"]),
                _fmt(s["nodes_explored_mean"], digits=3),
                _fmt(s["nodes_used_mean"], digits=3),
                _fmt(s["min_clearance_m"], " mm", 1e3),
                _fmt(s["min_clearance_excl_intrusions_m"], " mm", 1e3),
                _fmt(s["median_min_clearance_m"], " mm", 1e3),
                _fmt(s["replans_mean"]),
                _fmt(s["loop_rate_hz"], " Hz"),
                _pct(s["tick_miss_rate"]),
                _fmt(s["pred_to_act_p95_s"], " ms", 1e3),
                _pct(s["contact_rate"]),
                str(s["missed_hazards"]),
                _pct(s["task_time_overhead"]),
                _pct(s["completed_rate"]),
            ]
        )
    return _table(
        [
            "method",
            "trials",
            "nodes explored",
            "nodes used",
            "min clearance",
            "min clearance (excl. intrusions)",
            "median min clearance",
            "replans / trial",
            "loop rate",
            "tick misses",
            "pred-to-act p95",
            "contact rate",
            "missed hazards",
            "task-time overhead",
            "completed",
        ],
        rows,
    )


def _comparison(res: dict[str, dict]) -> list[str]:
    lines = []
    ours = res.get("ours", {}).get("all")
    if not ours or not ours["trials"]:
        return ["(no trials of `ours` to compare against)"]
    for b in ("no_prediction", "static_person", "constant_velocity", "rrtconnect"):
        s = res.get(b, {}).get("all")
        if not s or not s["trials"]:
            continue
        dmed = (_f(ours["median_min_clearance_m"]) or 0) - (_f(s["median_min_clearance_m"]) or 0)
        dmin = (_f(ours["min_clearance_m"]) or 0) - (_f(s["min_clearance_m"]) or 0)
        lines.append(
            f"- **ours vs {b}**: median minimum clearance {dmed * 1e3:+.0f} mm, worst-trial "
            f"clearance {dmin * 1e3:+.0f} mm, contacts {ours['contacts']} vs {s['contacts']} "
            f"({_pct(ours['contact_rate'])} vs {_pct(s['contact_rate'])}), missed hazards "
            f"{ours['missed_hazards']} vs {s['missed_hazards']}."
        )
    s = res.get("ssm", {}).get("all")
    if s and s["trials"]:
        lines.append(
            f"- **ours vs plain SSM** (productivity): task-time overhead "
            f"{_pct(ours['task_time_overhead'])} vs {_pct(s['task_time_overhead'])} "
            f"(mean task time {_fmt(ours['task_time_s_mean'], ' s')} vs "
            f"{_fmt(s['task_time_s_mean'], ' s')}; completed {_pct(ours['completed_rate'])} vs "
            f"{_pct(s['completed_rate'])}; hold time per trial "
            f"{_fmt(ours['hold_time_s_mean'], ' s')} vs {_fmt(s['hold_time_s_mean'], ' s')})."
        )
    return lines or ["(no baselines in this campaign)"]


def _targets(res: dict[str, dict], wall_s: float | None) -> list[str]:
    s = res.get("ours", {}).get("all")
    if not s or not s["trials"]:
        return ["(no trials of `ours`)"]

    def mark(ok: bool | None) -> str:
        return "n/a" if ok is None else ("PASS" if ok else "FAIL")

    p95 = _f(s["plan_latency_p95_s"])
    p2a = _f(s["pred_to_act_p95_s"])
    miss = _f(s["tick_miss_rate"])
    cl = _f(s["min_clearance_excl_intrusions_m"])
    rows = [
        ["zero contacts", str(s["contacts"]), mark(s["contacts"] == 0)],
        [
            "min clearance >= 250 mm (excl. person-initiated intrusions)",
            _fmt(cl, " mm", 1e3),
            mark(None if cl is None else (cl >= 0.25 and s["missed_hazards"] == 0)),
        ],
        [
            "planning latency p95 <= 100 ms",
            _fmt(p95, " ms", 1e3),
            mark(None if p95 is None else p95 <= 0.1),
        ],
        [
            "prediction-to-actuation p95 <= 50 ms",
            _fmt(p2a, " ms", 1e3),
            mark(None if p2a is None else p2a <= 0.05),
        ],
        [
            "10 Hz loop misses <= 1 % of ticks",
            _pct(miss),
            mark(None if miss is None else miss <= 0.01),
        ],
    ]
    if wall_s is not None:
        rows.append(["campaign wall time (this run)", f"{wall_s / 60:.1f} min", "info"])
    return [_table(["target (ours, all scenarios)", "measured", ""], rows)]


def _markdown(summary: dict, df, figures: list[str], command: str | None, wall_s) -> str:
    meta, res = summary["meta"], summary["results"]
    from hrc_ompl.campaign.scenarios import builtin_scenarios

    out = ["# hrc-ompl scenario campaign", ""]
    if command:
        out += ["Command:", "", f"    {command}", ""]
    out += [
        f"{meta['trials']} finished trials ({meta.get('errors', 0)} errors); "
        f"τ = {meta['tau']:g}, d_th = {meta['d_th_m']:g} m; plant: {', '.join(meta['plants'])}; "
        f"latency model: {', '.join(meta['latency_modes'])}; clearance target "
        f"{_fmt(meta['clearance_target_m'], ' mm', 1e3)}.",
        "",
        "Methods: "
        + "; ".join(f"`{m}` = {METHOD_LABELS.get(m, m)}" for m in meta["methods"])
        + ".",
        "",
    ]
    builtins = builtin_scenarios()
    out += [
        "Scenarios: "
        + "; ".join(
            f"**{s}** {builtins[s].description}" if s in builtins else f"**{s}**"
            for s in meta["scenarios"]
        )
        + ".",
        "",
    ]
    out += ["## Targets (ours)", "", *_targets(res, wall_s), ""]
    out += [
        "## Table 1: planning time per method",
        "",
        "Latency is simulated time charged for one planner call (measured wall clock in "
        "the `measured` latency model); pooled over every call.",
        "",
        _planning_table(res),
        "",
    ]
    out += [
        "## Table 2: performance metrics",
        "",
        "Nodes per replan (mean of trial means); clearance is the ground-truth minimum "
        "robot-person capsule distance per trial (minimum / median over trials); "
        "pred-to-act p95 is the worst trial's p95 (forecast ready -> decision at the "
        "drives); task-time overhead is the mean over completed trials against the same "
        "task with no person.",
        "",
        _performance_table(res),
        "",
    ]
    out += ["## Baselines against ours", "", *_comparison(res), ""]
    scen = sorted({s for by in res.values() for s in by if s != "all"})
    if len(scen) > 1:
        out += ["## Per-scenario breakdown", ""]
        for sc in scen:
            out += [f"### {sc}", "", _performance_table(res, sc), "", _planning_table(res, sc), ""]
    from hrc_ompl.campaign.runner import ARM_CLOSING_MPS

    out += [
        "## Person-initiated intrusions",
        "",
        "A breach step (clearance below the target) is the arm's doing when the arm's own "
        "motion over that step, the person held still, closed the exact capsule distance "
        f"faster than {ARM_CLOSING_MPS * 1e3:g} mm/s — a retreat or detour swinging a link "
        "closer counts against the arm — unless the arm was finishing a stop (hold) issued "
        "before that breach began: the person walked into its stopping envelope (ISO/TS "
        "15066's stopping distance). A trial is person-initiated when no breach step is the "
        "arm's doing. "
        "Such trials are excluded from the clearance target and listed here: the monitor "
        "states seen during the breach, the largest closing speed of the arm's motion "
        "(at most the threshold here) and of the person's.",
        "",
        _intrusion_table(summary["intrusions"]) if summary["intrusions"] else "None.",
        "",
    ]
    if summary.get("intrusions_reclassified"):
        out += [
            "Person-initiated under the earlier state-based rule (arm at rest or not under a "
            "nominal/avoid command) but the arm's doing under this rule (counted as missed "
            "hazards):",
            "",
            _intrusion_table(summary["intrusions_reclassified"]),
            "",
        ]
    if summary["faults"]:
        out += [
            "## Faults",
            "",
            "Per fault set: contacts, minimum clearance, protective holds (holds entered "
            "because of a detected fault or a planner failure/timeout, mean per trial), "
            "faults the monitor detected (onsets per trial) and the time it held the arm "
            "while one was active, time to recover (end of the fault window until the arm "
            "drives again), missed hazards (clearance breaches with the arm driving; "
            "'new' counts those whose fault-free trial of the same seed did not miss). "
            "The bar: zero missed hazards (the arm avoids or holds).",
            "",
        ]
        for m, by in summary["faults"].items():
            rows = [
                [
                    f,
                    str(s["trials"]),
                    str(s["contacts"]),
                    _fmt(s["min_clearance_m"], " mm", 1e3),
                    _fmt(s["fault_holds_mean"]),
                    _fmt(s["faults_detected_mean"]),
                    _fmt(s.get("fault_hold_s_mean"), " s"),
                    _fmt(s["time_to_recover_median_s"], " s"),
                    _fmt(s["time_to_recover_max_s"], " s"),
                    str(s["missed_hazards"]),
                    str(s.get("missed_hazards_new", "n/a")),
                    "PASS" if s["missed_hazards"] == 0 else "FAIL",
                ]
                for f, s in by.items()
            ]
            out += [
                f"### {m}",
                "",
                _table(
                    [
                        "fault",
                        "trials",
                        "contacts",
                        "min clearance",
                        "protective holds / trial",
                        "faults detected / trial",
                        "held with a fault active",
                        "recover (median)",
                        "recover (max)",
                        "missed hazards",
                        "new vs fault-free seed",
                        "bar",
                    ],
                    rows,
                ),
                "",
            ]
    for knob, label in (("tau", "τ"), ("d_th_m", "d_th (m)")):
        if summary["sweep"].get(knob):
            out += [f"## Sensitivity to {label}", ""]
            for m, pts in summary["sweep"][knob].items():
                rows = [
                    [
                        f"{p[knob]:g}",
                        str(p["trials"]),
                        _pct(p["intervention_rate"]),
                        _fmt(p["replans_mean"]),
                        _fmt(p["min_clearance_m"], " mm", 1e3),
                        _fmt(p["median_min_clearance_m"], " mm", 1e3),
                        _pct(p["contact_rate"]),
                        _pct(p["task_time_overhead"]),
                    ]
                    for p in pts
                ]
                out += [
                    f"### {m}",
                    "",
                    _table(
                        [
                            label,
                            "trials",
                            "intervention rate",
                            "replans / trial",
                            "min clearance",
                            "median min clearance",
                            "contact rate",
                            "task-time overhead",
                        ],
                        rows,
                    ),
                    "",
                ]
    errs = df[df["status"] != "ok"] if not df.empty else df
    if len(errs):
        out += [
            "## Errors",
            "",
            _table(["trial", "error"], [[r.trial_id, str(r.error)] for r in errs.itertuples()]),
            "",
        ]
    if figures:
        out += ["## Figures", ""] + [f"![{Path(f).stem}]({Path(f).name})" for f in figures] + [""]
    return "\n".join(out)


# ------------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plot_clearance(base, path: Path, target_m: float) -> Path | None:
    methods = _order(base["method"].unique())
    if not methods:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(max(6, 1.4 * len(methods) + 2), 4.2), constrained_layout=True)
    data = [
        base.loc[base["method"] == m, "min_clearance_m"].astype(float).clip(lower=-0.05).to_numpy()
        * 1e3
        for m in methods
    ]
    ax.boxplot(data, showfliers=False)
    ax.set_xticks(range(1, len(methods) + 1), methods, rotation=15)
    scen = sorted(base["scenario"].unique())
    colours = plt.get_cmap("tab10")
    rng = np.random.default_rng(0)
    for i, m in enumerate(methods):
        dm = base[base["method"] == m]
        for k, sc in enumerate(scen):
            v = (
                dm.loc[dm["scenario"] == sc, "min_clearance_m"].astype(float).clip(lower=-0.05)
                * 1e3
            )
            ax.scatter(
                i + 1 + rng.uniform(-0.18, 0.18, len(v)),
                v,
                s=12,
                color=colours(k),
                alpha=0.8,
                label=sc if i == 0 else None,
            )
    ax.axhline(target_m * 1e3, color="#d02020", ls="--", lw=1, label=f"{target_m * 1e3:.0f} mm")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylabel("minimum clearance per trial (mm)")
    ax.set_title("Clearance distribution per method")
    ax.legend(fontsize=8, ncol=2)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_latency(base, details, path: Path) -> Path | None:
    methods = _order(base["method"].unique())
    lat = {}
    for m in methods:
        v = []
        for tid in base.loc[base["method"] == m, "trial_id"]:
            v.extend(x for x in details.get(tid, {}).get("plan_latencies_s", []) if x is not None)
        if v:
            lat[m] = np.asarray(v) * 1e3
    if not lat:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.2), constrained_layout=True)
    hi = max(float(np.max(v)) for v in lat.values())
    lo = max(0.05, min(float(np.min(v)) for v in lat.values()))
    bins = np.geomspace(lo, max(hi, lo * 10), 40)
    for m, v in lat.items():
        ax.hist(v, bins=bins, histtype="step", lw=1.6, label=f"{m} (n={len(v)})")
    ax.set_xscale("log")
    ax.axvline(100.0, color="#d02020", ls="--", lw=1, label="100 ms")
    ax.set_xlabel("planning latency per call (ms)")
    ax.set_ylabel("planner calls")
    ax.set_title("Planning latency")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def representative_trial(base, details) -> str | None:
    """A trial of ``ours`` with replans (S4, then S2, preferred): the median by replans."""
    cand = base[(base["method"] == "ours") & (base["replans"].astype(float) > 0)]
    if cand.empty:
        cand = base[base["replans"].astype(float) > 0]
    if cand.empty:
        cand = base
    if cand.empty:
        return None
    for sc in ("S4", "S2"):
        if (cand["scenario"] == sc).any():
            cand = cand[cand["scenario"] == sc]
            break
    cand = cand[cand["trial_id"].isin(list(details))]
    if cand.empty:
        return None
    cand = cand.sort_values(["replans", "seed"])
    return str(cand.iloc[len(cand) // 2]["trial_id"])


def result_from_detail(detail: dict) -> Any:
    """Rebuild a :class:`~hrc_ompl.execution.metrics.TrialResult` from a trial's detail file.

    JSON nulls become NaN in float fields; the per-step loop log is not stored (``log=None``).
    """
    from dataclasses import MISSING, fields

    from hrc_ompl.execution.metrics import TrialResult, TrialSeries

    kw: dict[str, Any] = {}
    for f in fields(TrialResult):
        if f.name == "log":
            continue
        if f.name == "series":
            s = detail.get("series")
            if s:
                arr = {
                    k: np.array([np.nan if x is None else x for x in v], dtype=float)
                    for k, v in s.items()
                }
                arr["state"] = np.asarray(s.get("state", []), dtype=np.int64)
                names = {g.name for g in fields(TrialSeries)}
                kw["series"] = TrialSeries(**{k: v for k, v in arr.items() if k in names})
            continue
        if f.name in detail:
            v = detail[f.name]
            if v is None and "float" in str(f.type):
                v = math.nan
            if f.name == "contact_links":
                v = tuple(v or ())
            kw[f.name] = v
        elif f.default is MISSING and f.default_factory is MISSING:
            kw[f.name] = math.nan if "float" in str(f.type) else None
    return TrialResult(**kw)


def _plot_timeline(tid: str, detail: dict, path: Path, tau: float, target_m: float) -> Path | None:
    from hrc_ompl.execution.plots import plot_trial

    if not detail.get("series"):
        return None
    res = result_from_detail(detail)
    title = (
        f"{res.scenario} / {res.method} seed {res.seed}: {res.replans} replans, "
        f"min clearance {_fmt(res.min_clearance_m, ' mm', 1e3)}"
    )
    try:
        return plot_trial(res, path, tau=tau, clearance_target_m=target_m, title=title)
    except Exception as exc:  # a plotting problem must not lose the report
        logger.warning("APF timeline of %s not drawn: %s: %s", tid, type(exc).__name__, exc)
        return None


def _plot_sensitivity(sweep: dict, path: Path) -> Path | None:
    knobs = [k for k in ("tau", "d_th_m") if sweep.get(k)]
    if not knobs:
        return None
    plt = _plt()
    metrics = [
        ("intervention_rate", "intervention rate", 100.0, "%"),
        ("min_clearance_m", "min clearance", 1e3, "mm"),
        ("median_min_clearance_m", "median min clearance", 1e3, "mm"),
        ("task_time_overhead", "task-time overhead", 100.0, "%"),
    ]
    fig, axes = plt.subplots(
        len(knobs),
        len(metrics),
        figsize=(13, 3.2 * len(knobs)),
        constrained_layout=True,
        squeeze=False,
    )
    for r, knob in enumerate(knobs):
        for c, (key, label, scale, unit) in enumerate(metrics):
            ax = axes[r, c]
            for m, pts in sweep[knob].items():
                x = [p[knob] for p in pts]
                y = [(_f(p[key]) if _f(p[key]) is not None else np.nan) for p in pts]
                ax.plot(x, np.asarray(y, dtype=float) * scale, "o-", label=m)
            ax.set_xlabel("τ" if knob == "tau" else "d_th (m)")
            ax.set_ylabel(f"{label} ({unit})")
            if key == "min_clearance_m":
                ax.axhline(250, color="#d02020", ls="--", lw=1)
            if r == 0 and c == 0:
                ax.legend(fontsize=8)
    fig.suptitle("Sensitivity to τ and d_th")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _plot_faults(faults: dict, path: Path, target_m: float) -> Path | None:
    if not faults:
        return None
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
    for m, by in faults.items():
        names = list(by)
        x = np.arange(len(names))
        axes[0].plot(
            x, [(_f(by[f]["min_clearance_m"]) or np.nan) * 1e3 for f in names], "o-", label=m
        )
        axes[1].plot(x, [by[f]["missed_hazards"] for f in names], "s-", label=m)
        for ax in axes:
            ax.set_xticks(x, names, rotation=35, ha="right")
    axes[0].axhline(target_m * 1e3, color="#d02020", ls="--", lw=1)
    axes[0].set_ylabel("min clearance over trials (mm)")
    axes[1].set_ylabel("missed hazards (trials)")
    axes[0].legend(fontsize=8)
    fig.suptitle("Faults: clearance and missed hazards")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(
    out_dir: str | Path,
    *,
    tau: float = 20.0,
    d_th_m: float = 0.6,
    command: str | None = None,
    wall_s: float | None = None,
) -> dict:
    """Write ``summary.json``, ``report.md`` and the PNGs into ``out_dir``; returns the summary."""
    out_dir = Path(out_dir)
    df = load_rows(out_dir)
    summary = summarize(df, out_dir, tau=tau, d_th_m=d_th_m)
    figures: list[str] = []
    if not df.empty:
        ok = df[df["status"] == "ok"]
        base = ok[
            (ok["fault"] == "none")
            & np.isclose(ok["tau"].astype(float), tau)
            & np.isclose(ok["d_th_m"].astype(float), d_th_m)
        ]
        target = float(summary["meta"].get("clearance_target_m") or 0.25)
        details = _details(out_dir, base["trial_id"])
        for fig in (
            _plot_clearance(base, out_dir / "clearance_by_method.png", target),
            _plot_latency(base, details, out_dir / "plan_latency_hist.png"),
        ):
            if fig is not None:
                figures.append(str(fig))
        tid = representative_trial(base, details)
        if tid is not None:
            fig = _plot_timeline(tid, details[tid], out_dir / "apf_timeline.png", tau, target)
            if fig is not None:
                figures.append(str(fig))
                summary["meta"]["representative_trial"] = tid
        for fig in (
            _plot_sensitivity(summary["sweep"], out_dir / "sensitivity.png"),
            _plot_faults(summary["faults"], out_dir / "faults.png", target),
        ):
            if fig is not None:
                figures.append(str(fig))
    if wall_s is not None:
        summary["meta"]["wall_s"] = float(wall_s)
    if command:
        summary["meta"]["command"] = command
    summary["meta"]["figures"] = [Path(f).name for f in figures]
    summary = _clean(summary)
    tmp = out_dir / "summary.json.tmp"
    tmp.write_text(json.dumps(summary, indent=1, allow_nan=False, default=_default))
    tmp.replace(out_dir / "summary.json")
    (out_dir / "report.md").write_text(_markdown(summary, df, figures, command, wall_s))
    return summary


def _clean(x: Any) -> Any:
    """NaN/inf -> None and numpy scalars -> Python, recursively (strict JSON)."""
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, float | np.floating):
        return _f(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


def _default(x: Any) -> Any:
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return _f(x)
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
