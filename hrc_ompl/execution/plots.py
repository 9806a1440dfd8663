"""Figures of a trial (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hrc_ompl.execution.events import MonitorState
from hrc_ompl.execution.metrics import TrialResult

__all__ = ["plot_trial"]

_STATE_COLOURS = {
    MonitorState.HOLD: "#f4c542",
    MonitorState.REPLAN: "#f08a24",
    MonitorState.AVOID: "#7cc47c",
}


def _state_intervals(
    transitions: list[dict], t_end: float
) -> list[tuple[MonitorState, float, float]]:
    """``(state, t0, t1)`` spans from the transition log (dicts as in ``TrialResult``)."""
    out = []
    cur, since = MonitorState.NOMINAL, 0.0
    for tr in transitions:
        dst = MonitorState(tr["dst"])
        if dst is cur:
            continue
        out.append((cur, since, tr["t_s"]))
        cur, since = dst, tr["t_s"]
    out.append((cur, since, max(t_end, since)))
    return out


def plot_trial(
    result: TrialResult,
    path: str | Path,
    *,
    tau: float = 20.0,
    clearance_target_m: float = 0.25,
    title: str | None = None,
) -> Path:
    """Clearance (top) and APF risk (bottom) over sim time, replans marked; saved as PNG.

    Shaded bands show the monitor's HOLD / REPLAN / AVOID states; dashed
    vertical lines are planner calls (red = failed, green = committed).
    Returns the written path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result.series
    if s is None:
        raise ValueError("result has no time series")
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, (ax_c, ax_u) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True, constrained_layout=True)
    t = np.asarray(s.t_s)
    cl = np.asarray(s.clearance_m, dtype=float)
    t_cl = t
    if result.log is not None and len(result.log.t_s):
        t_cl, cl = result.log.t_s, np.asarray(result.log.clearance_m, dtype=float)
    cl = np.where(np.isfinite(cl), cl, np.nan)
    ax_c.plot(t_cl, cl * 1000.0, color="#2060c0", lw=1.6, label="clearance (ground truth)")
    ax_c.axhline(
        clearance_target_m * 1000.0,
        color="k",
        ls=":",
        lw=1,
        label=f"{clearance_target_m * 1000:.0f} mm",
    )
    if result.log is not None and len(result.log.clearance_m):
        i = int(np.argmin(result.log.clearance_m))
        if np.isfinite(result.log.clearance_m[i]):
            ax_c.plot(
                result.log.t_s[i],
                result.log.clearance_m[i] * 1000.0,
                "v",
                color="#c02020",
                label=f"min {result.log.clearance_m[i] * 1000:.0f} mm",
            )
    ax_c.set_ylabel("clearance (mm)")
    ax_c.legend(loc="upper right", fontsize=8)
    u = np.asarray(s.risk, dtype=float)
    u_plot = np.where(np.isfinite(u), u, np.nan)
    ax_u.plot(t, u_plot, color="#a03090", lw=1.6, label="APF U (1 s prefix)")
    ax_u.plot(
        t,
        np.where(np.isfinite(s.risk_current), s.risk_current, np.nan),
        color="#a03090",
        lw=0.8,
        ls="--",
        alpha=0.6,
        label="U holding the current pose",
    )
    ax_u.axhline(tau, color="#d02020", lw=1.2, label=f"τ = {tau:g}")
    ax_u.set_ylabel("APF U")
    ax_u.set_xlabel("simulated time (s)")
    t_end = float(t[-1]) if len(t) else 0.0
    for state, t0, t1 in _state_intervals(result.transitions, t_end):
        colour = _STATE_COLOURS.get(state)
        if colour is None:
            continue
        for ax in (ax_c, ax_u):
            ax.axvspan(t0, t1, color=colour, alpha=0.25, lw=0)
    for rec in result.replan_records:
        colour = "#20a040" if rec["committed"] else "#d02020"
        for ax in (ax_c, ax_u):
            ax.axvline(rec["t_trigger_s"], color=colour, ls="--", lw=0.9)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c, alpha=0.4) for c in _STATE_COLOURS.values()]
    labels = [st.value for st in _STATE_COLOURS]
    ax_u.legend(
        list(ax_u.get_legend_handles_labels()[0]) + handles,
        list(ax_u.get_legend_handles_labels()[1]) + labels,
        loc="upper right",
        fontsize=8,
        ncol=2,
    )
    fig.suptitle(
        title
        or f"{result.scenario} / {result.method}: replans {result.replans}, "
        f"contact {'yes' if result.contact else 'no'}"
    )
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
