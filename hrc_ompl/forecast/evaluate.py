"""Forecast evaluation: MPJPE per horizon, per-joint errors, calibration, the overlay figure.

- MPJPE (mean per-joint position error, mm) at 100, 200, 400, 600, 800 and
  1000 ms, in the world frame (absolute positions, what the planner uses)
  and root-relative (L3 subtracted from truth and forecast; the 14 other
  joints; comparable with the literature).
- Calibration: the fraction of true future joints inside the ``k``-sigma
  ball (radius ``k * spread``) around the forecast, for k = 1, 2, 3 and
  every horizon step; only for predictors that return a spread.

Torch-free: it calls predictors through the :class:`~hrc_ompl.forecast.base.Predictor`
interface.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.errors import InputError
from hrc_ompl.forecast.data import WindowSet
from hrc_ompl.human import BONES, JOINTS, ROOT

HORIZONS_MS = (100, 200, 400, 600, 800, 1000)
SIGMAS = (1, 2, 3)


@dataclass(frozen=True)
class PredictorReport:
    """Evaluation of one predictor on one window set.

    mpjpe_world_mm / mpjpe_root_mm: ``(H,)`` per horizon step;
    per_joint_world_mm: ``(H, 15)``; coverage: ``(3, H)`` for k = 1, 2, 3 or None;
    mean_spread_mm: ``(H,)`` or None; ms_per_window: wall time per window (batched).
    """

    name: str
    n_windows: int
    dt_s: float
    mpjpe_world_mm: NDArray[np.float64]
    mpjpe_root_mm: NDArray[np.float64]
    per_joint_world_mm: NDArray[np.float64]
    coverage: NDArray[np.float64] | None
    mean_spread_mm: NDArray[np.float64] | None
    ms_per_window: float

    def at_ms(self, values: NDArray) -> dict[str, float]:
        """Pick the :data:`HORIZONS_MS` entries of a ``(H,)`` array -> {"100": v, ...}."""
        out = {}
        for ms in HORIZONS_MS:
            k = int(round(ms / 1000.0 / self.dt_s)) - 1
            if 0 <= k < len(values):
                out[str(ms)] = round(float(values[k]), 2)
        return out

    def to_json(self) -> dict:
        d = {
            "n_windows": self.n_windows,
            "mpjpe_world_mm": self.at_ms(self.mpjpe_world_mm),
            "mpjpe_root_mm": self.at_ms(self.mpjpe_root_mm),
            "ms_per_window": round(self.ms_per_window, 4),
        }
        if self.coverage is not None:
            d["coverage_1sigma"] = self.at_ms(self.coverage[0])
            d["coverage_2sigma"] = self.at_ms(self.coverage[1])
            d["coverage_3sigma"] = self.at_ms(self.coverage[2])
        return d


def forecast_arrays(
    predictor, ws: WindowSet, batch: int = 512
) -> tuple[NDArray, NDArray | None, float]:
    """Run a predictor over all windows: means ``(N, H, 15, 3)``, spreads ``(N, H, 15)`` or None."""
    means, spreads = [], []
    has_spread = True
    t0 = time.perf_counter()
    for s in range(0, len(ws), batch):
        fs = predictor.predict_batch(ws.histories[s : s + batch], ws.masks[s : s + batch])
        means.append(np.stack([f.mean for f in fs]))
        if any(f.spread is None for f in fs):
            has_spread = False
        else:
            spreads.append(np.stack([f.spread for f in fs]))
    dt = time.perf_counter() - t0
    mean = np.concatenate(means)
    spread = np.concatenate(spreads) if has_spread and spreads else None
    return mean, spread, 1000.0 * dt / max(len(ws), 1)


def evaluate_predictor(predictor, ws: WindowSet, *, name: str | None = None) -> PredictorReport:
    """MPJPE, per-joint errors and calibration of ``predictor`` on ``ws``."""
    if len(ws) == 0:
        raise InputError("the window set is empty")
    mean, spread, ms = forecast_arrays(predictor, ws)
    fut = ws.futures
    if mean.shape != fut.shape:
        raise InputError(f"forecast shape {mean.shape} does not match the futures {fut.shape}")
    err = np.linalg.norm(mean - fut, axis=-1)  # (N, H, 15)
    rel_p = mean - mean[:, :, ROOT : ROOT + 1]
    rel_t = fut - fut[:, :, ROOT : ROOT + 1]
    others = [j for j in range(len(JOINTS)) if j != ROOT]
    err_root = np.linalg.norm(rel_p - rel_t, axis=-1)[:, :, others]
    cov = msp = None
    if spread is not None:
        cov = np.stack([(err <= k * spread).mean(axis=(0, 2)) for k in SIGMAS])
        msp = 1000.0 * spread.mean(axis=(0, 2))
    return PredictorReport(
        name=name or getattr(predictor, "name", type(predictor).__name__), n_windows=len(ws),
        dt_s=float(getattr(predictor, "dt_s", 0.1)), mpjpe_world_mm=1000.0 * err.mean(axis=(0, 2)),
        mpjpe_root_mm=1000.0 * err_root.mean(axis=(0, 2)),
        per_joint_world_mm=1000.0 * err.mean(axis=0), coverage=cov, mean_spread_mm=msp,
        ms_per_window=ms,
    )  # fmt: skip


def evaluate(predictors: dict, ws: WindowSet) -> dict[str, PredictorReport]:
    """:func:`evaluate_predictor` for every ``{name: predictor}``."""
    return {n: evaluate_predictor(p, ws, name=n) for n, p in predictors.items()}


def render_report(reports: dict[str, PredictorReport], title: str = "") -> str:
    """Plain-text tables: MPJPE (world, root-relative), per joint at 1 s, calibration."""
    lines = []
    if title:
        lines += [f"== {title} ==", ""]
    any_r = next(iter(reports.values()))
    hdr = "".join(f"{ms:>8d}" for ms in HORIZONS_MS)
    for label, key in (("world-frame MPJPE (mm)", "mpjpe_world_mm"),
                       ("root-relative MPJPE (mm)", "mpjpe_root_mm")):  # fmt: skip
        lines.append(f"{label}, {any_r.n_windows} windows; horizon ms:")
        lines.append(f"{'predictor':<24}{hdr}")
        for n, r in reports.items():
            vals = r.at_ms(getattr(r, key))
            lines.append(f"{n:<24}" + "".join(f"{vals.get(str(ms), float('nan')):>8.1f}"
                                              for ms in HORIZONS_MS))  # fmt: skip
        lines.append("")
    last = any_r.per_joint_world_mm.shape[0] - 1
    lines.append(f"per-joint world MPJPE at {1000 * any_r.dt_s * (last + 1):.0f} ms (mm)")
    lines.append(f"{'joint':<8}" + "".join(f"{n[:14]:>15}" for n in reports))
    for j, jn in enumerate(JOINTS):
        lines.append(f"{jn:<8}" + "".join(f"{r.per_joint_world_mm[last, j]:>15.1f}"
                                          for r in reports.values()))  # fmt: skip
    lines.append("")
    for n, r in reports.items():
        if r.coverage is None:
            continue
        steps = r.coverage.shape[1]
        lines.append(f"calibration of {n}: fraction of true joints inside the k-sigma ball")
        lines.append(
            f"{'k':<8}" + "".join(f"{100 * r.dt_s * (h + 1) * 10:>7.0f}" for h in range(steps))
        )
        for i, k in enumerate(SIGMAS):
            lines.append(f"{k:<8}" + "".join(f"{100 * c:>6.1f}%" for c in r.coverage[i]))
        lines.append(f"{'spread':<8}" + "".join(f"{s:>5.0f}mm" for s in r.mean_spread_mm))
        lines.append("")
    return "\n".join(lines)


def forecast_figure(
    ws: WindowSet, predictors: dict, path: str | Path, *, n_examples: int = 3, seed: int = 0
) -> Path:
    """PNG of measured poses vs the 1 s forecasts of each predictor, overlaid.

    Picks ``n_examples`` windows from different clips (the most moving ones),
    draws the last observed pose (grey), the measured pose 1 s later (black)
    and each predictor's 1 s forecast (coloured), with the root paths.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    motion = np.linalg.norm(ws.futures[:, -1] - ws.histories[:, -1], axis=-1).mean(axis=-1)
    picks: list[int] = []
    rng = np.random.default_rng(seed)
    for cid in rng.permutation(np.unique(ws.clip_ids)):
        idx = np.flatnonzero(ws.clip_ids == cid)
        picks.append(int(idx[np.argmax(motion[idx])]))
        if len(picks) == n_examples:
            break
    sub = ws.subset(np.array(picks))
    preds = {n: forecast_arrays(p, sub)[0] for n, p in predictors.items()}
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig = plt.figure(figsize=(5 * len(picks), 5))
    for i in range(len(picks)):
        ax = fig.add_subplot(1, len(picks), i + 1, projection="3d")

        def draw(p, ax=ax, **kw):
            for a, b in BONES:
                ax.plot(*np.stack([p[a], p[b]]).T, **kw)
                kw.pop("label", None)

        draw(sub.histories[i, -1], color="0.7", lw=1.5, label="now (observed)")
        draw(sub.futures[i, -1], color="k", lw=2.5, label="measured +1 s")
        ax.plot(*sub.futures[i, :, ROOT].T, color="k", lw=1, ls=":")
        for c, (n, m) in enumerate(preds.items()):
            draw(m[i, -1], color=colors[c % len(colors)], lw=1.5, ls="--", label=f"{n} +1 s")
            ax.plot(*m[i, :, ROOT].T, color=colors[c % len(colors)], lw=1, ls=":")
        pts = np.concatenate(
            [sub.histories[i, -1], sub.futures[i, -1]] + [m[i, -1] for m in preds.values()]
        )
        ctr = pts.mean(axis=0)
        half = max(np.ptp(pts[:, :2], axis=0).max() / 2 + 0.1, 0.6)
        top = max(1.9, pts[:, 2].max() + 0.1)
        ax.set_xlim(ctr[0] - half, ctr[0] + half)
        ax.set_ylim(ctr[1] - half, ctr[1] + half)
        ax.set_zlim(0.0, top)
        ax.set_box_aspect((2 * half, 2 * half, top))  # equal scale on every axis
        ax.set_title(ws.clip_names[int(sub.clip_ids[i])][:40], fontsize=9)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.set_zlabel("z (m)")
        if i == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("measured pose vs 1 s forecast (test split)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
