"""A-RRT*: the paper's APF-guided bidirectional RRT*, as batched numpy (no OMPL).

Algorithm 1, as implemented here (one iteration = one batched check):

1. **Direct attempt.** The straight segment start → goal is checked first;
   if it is admissible the search is skipped.
2. **Two trees**, rooted at the start (``T_s``) and the goal (``T_g``); the
   active tree ``T_a`` grows, the other ``T_b`` connects, then they swap.
3. **Sample** (:class:`~hrc_ompl.planners.sampling.GoalBiasedSampler`):
   Gaussian around ``T_b``'s root with a 10 % exact-root bias, otherwise
   uniform; candidates in collision or with ``U >= τ`` are pruned (APF
   pruning), a batch at a time.
4. **Steer** from the nearest node of ``T_a`` by at most Δ, modulo 2π
   (``q_new = q_near + Δ·d/‖d‖``, ``d = wrap(q_rand − q_near)``).
5. **Check** the new edge(s) and, speculatively, the connection line from
   ``T_b``'s nearest node toward ``q_new`` — all interpolated points at the
   geometric edge resolution, collision and APF risk, in *one* batched call.
6. **Rewire** (optional): choose the cheapest admissible parent among the
   neighbours within the rewire radius and reparent neighbours through
   ``q_new`` when that lowers their cost (``length + λ_H ∫U ds``), each
   step one batched call.
7. **Connect**: ``T_b`` advances along the admissible part of the line (a
   node every Δ); reaching ``q_new`` joins the trees. Then swap.
8. **Time cap**: the stop condition is polled every iteration; a node
   budget per attempt restarts the trees when spent.
9. **Smooth**: random shortcuts between checked points of the path, a
   batch of candidates per call, each re-checked with the same rules
   (collision, APF, escape), applied greedily by length saved.

Rules every checked point obeys (:mod:`hrc_ompl.validity.core`):

- collision-free, with ``step_m`` of clearance from the workcell (which
  proves the continuous edge clear), except on edges of a start or goal that
  is itself closer;
- ``U < τ_p = (1 − risk_margin) τ``; above it only on an *escape ramp*
  (risk strictly falling, in tree order from a root: out of an unsafe start,
  or away from a goal inside the margin band). Read in path order the goal
  tree's ramp is an *approach ramp* of strictly rising risk, so a joined
  path is: falling ramp, below ``τ_p``, rising ramp — never back up;
- inside the joint limits once unwrapped (each node carries its unwrapped
  joint values from its root; a join checks the goal tree's values shifted
  into the start's branch), when ``limits`` are given.

Risk is evaluated lazily: edges are probed, then every point's collision
and every ``risk_stride``-th point's risk are checked during the search;
the returned path's remaining points are checked at the end (and the search
is redone with every point checked in the rare case one fails).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from hrc_ompl.planners.config import ARRTstarConfig, PlanStatus
from hrc_ompl.planners.sampling import GoalBiasedSampler
from hrc_ompl.validity.core import (
    EdgeResolution,
    SegmentCheck,
    StateEvaluator,
    admissible_prefix,
    check_segments,
    is_admissible_path,
)

__all__ = ["CoreResult", "TreeData", "kernel_threads", "plan_arrtstar", "tree_edges"]

logger = logging.getLogger(__name__)

TWO_PI = 2.0 * math.pi


@dataclass
class TreeData:
    """A finished tree for visualisation: nodes ``q (n, dim)`` and ``parent (n,)`` (-1 = root)."""

    q: NDArray[np.float64]
    parent: NDArray[np.int64]
    is_start: bool


def tree_edges(trees: list[TreeData], dim: int = 6) -> NDArray[np.float64]:
    """Parent → child edges of ``trees`` as one ``(E, 2, dim)`` array (rad, wrapped).

    ``E = Σ (n_t - 1)`` (every non-root node has one parent); an empty list
    gives ``(0, 2, dim)``.
    """
    parts = []
    for t in trees:
        child = np.flatnonzero(t.parent >= 0)
        if len(child):
            parts.append(np.stack([t.q[t.parent[child]], t.q[child]], axis=1))
    if not parts:
        return np.empty((0, 2, dim))
    return np.concatenate(parts, axis=0)


@dataclass
class CoreResult:
    """Everything :func:`plan_arrtstar` found (wrapped joint values)."""

    status: PlanStatus
    reason: str
    path: NDArray[np.float64] | None = None  # (N, dim) waypoints, wrapped
    dense: NDArray[np.float64] | None = None  # (M, dim) checked points along it
    dense_risk: NDArray[np.float64] | None = None  # (M,)
    nodes_explored: int = 0
    nodes_used: int = 0
    attempts: int = 0
    iterations: int = 0
    raw_length: float = math.nan
    length: float = math.nan
    cost: float = math.nan
    time_search_s: float = 0.0
    time_smooth_s: float = 0.0
    refined: bool = False  # the coarse-checked path failed its final check: re-searched fine
    trees: list[TreeData] = field(default_factory=list)


class _Tree:
    """Growable arrays of one tree; edge points stored per node (parent → node order)."""

    def __init__(
        self, root: NDArray, root_risk: float, is_start: bool, cap: int, root_w: NDArray
    ) -> None:
        dim = len(root)
        self.q = np.empty((cap, dim))
        self.w = np.empty((cap, dim))  # unwrapped joint values, continuous from the root
        self.parent = np.full(cap, -1, dtype=np.int64)
        self.cost = np.zeros(cap)
        self.risk = np.zeros(cap)
        self.edge_pts: list[NDArray | None] = [None] * cap
        self.edge_risk: list[NDArray | None] = [None] * cap
        self.n = 1
        self.q[0] = root
        self.w[0] = root_w
        self.risk[0] = root_risk
        self.is_start = is_start

    def _grow(self) -> None:
        cap = 2 * len(self.q)
        for name in ("q", "w", "parent", "cost", "risk"):
            old = getattr(self, name)
            new = np.empty((cap,) + old.shape[1:], dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)
        self.parent[self.n :] = -1
        self.edge_pts.extend([None] * (cap - len(self.edge_pts)))
        self.edge_risk.extend([None] * (cap - len(self.edge_risk)))

    def add(self, q, parent: int, cost: float, risk: float, pts, pts_risk, w) -> int:
        if self.n >= len(self.q):
            self._grow()
        i = self.n
        self.q[i] = q
        self.w[i] = w
        self.parent[i] = parent
        self.cost[i] = cost
        self.risk[i] = risk
        self.edge_pts[i] = pts
        self.edge_risk[i] = pts_risk
        self.n += 1
        return i

    def chain(self, i: int) -> list[int]:
        """Node indices from ``i`` up to the root."""
        out = [i]
        while self.parent[out[-1]] >= 0:
            out.append(int(self.parent[out[-1]]))
        return out

    def descendants(self, i: int) -> NDArray[np.int64]:
        par = self.parent[: self.n]
        mark = np.zeros(self.n, dtype=bool)
        mark[i] = True
        while True:
            nxt = mark | ((par >= 0) & mark[np.maximum(par, 0)])
            if (nxt == mark).all():
                return np.flatnonzero(mark)
            mark = nxt


def _diff(a: NDArray, b: NDArray, periodic: NDArray) -> NDArray:
    d = b - a
    return np.where(periodic, d - TWO_PI * np.round(d / TWO_PI), d)


def _wrap(q: NDArray, periodic: NDArray) -> NDArray:
    return np.where(periodic, np.mod(q + math.pi, TWO_PI) - math.pi, q)


def _fill_nan(u0: float, risk: NDArray) -> NDArray:
    """Risks with NaN (not evaluated) replaced by linear interpolation (for costs only)."""
    bad = np.isnan(risk)
    if not bad.any():
        return risk
    x = np.arange(len(risk) + 1)
    seq = np.concatenate([[u0], risk])
    ok = ~np.isnan(seq)
    return np.interp(x, x[ok], seq[ok])[1:]


def _edge_cost(u0: float, risk: NDArray, length: float, lam: float) -> float:
    """Trapezoid ``length + λ ∫ U ds`` over a segment's checked risks (after its start)."""
    m = len(risk)
    if lam == 0.0 or m == 0:
        return length
    risk = _fill_nan(u0, risk)
    # Σ_k (u_{k-1} + u_k) / 2 over the m sub-segments, u_{-1} = u0
    total = 0.5 * u0 + float(risk[:-1].sum()) + 0.5 * float(risk[-1])
    return length + lam * total * length / m


_BIG = 1 << 40
#: Shortcuts saving less than this fraction of the path length are not checked.
_MIN_SAVED = 1e-3


class _Planner:
    def __init__(
        self,
        evaluator: StateEvaluator,
        resolution: EdgeResolution,
        cfg: ARRTstarConfig,
        rng: np.random.Generator,
        stop: Callable[[], bool],
        low: NDArray,
        high: NDArray,
        tau: float,
    ) -> None:
        self.ev = evaluator
        self.res = resolution
        self.cfg = cfg
        self.rng = rng
        self.stop = stop
        self.per = evaluator.periodic
        self.low, self.high = low, high
        self.tau = tau  # validity threshold of start and goal
        self.tau_p = tau * (1.0 - cfg.risk_margin)  # planning threshold of new points
        self.lam = float(cfg.risk_weight)
        base = evaluator.collision_margin_m
        self.margin = max(base, resolution.step_m) if cfg.collision_margin else base
        self.m_start = self.m_goal = self.margin  # set per problem (roots may be closer)
        self.limits = None  # (lower, upper) of the unwrapped joint values, or None
        self.exact = False  # the path must unwrap to the goal exactly
        self.ws = self.wg = None  # real (unwrapped) start and goal
        self.nodes = 0
        self.iterations = 0
        self.fine = False
        self.verify_shortcuts = False  # evaluate every point of an accepted shortcut
        self._last_trees: list[TreeData] = []

    # -- checks --------------------------------------------------------------
    def _check(
        self, a, b, u0, margin, *, rise=False, max_points=None, complete_only=False
    ) -> SegmentCheck:
        return check_segments(
            self.ev,
            a,
            b,
            self.res,
            escape=True,
            rise=rise,
            u0=u0,
            tau=self.tau_p,
            margin=margin,
            max_points=max_points,
            stride=self.cfg.risk_stride,
            fine=self.fine,
            complete_only=complete_only,
        )

    def _in_limits(self, w: NDArray) -> bool:
        if self.limits is None:
            return True
        lo, hi = self.limits
        return bool(np.all(w >= lo - 1e-9) and np.all(w <= hi + 1e-9))

    def _root_margin(self, tree: _Tree, i: int) -> float:
        if i != 0:
            return self.margin
        return self.m_start if tree.is_start else self.m_goal

    # -- the search ----------------------------------------------------------
    def search(self, qs: NDArray, us: float, qg: NDArray, ug: float):
        cfg = self.cfg
        # 1. direct attempt
        margin = min(self.m_start, self.m_goal)
        chk = self._check(qs[None], qg[None], np.array([us]), margin, rise=ug >= self.tau_p,
                          complete_only=True)  # fmt: skip
        d0 = _diff(qs, qg, self.per)
        consistent = (
            self.ws is None or not self.exact or np.allclose(self.ws + d0, self.wg, atol=1e-9)
        )
        if self.ws is not None and not self._in_limits(self.ws + d0):
            consistent = False
        if (
            consistent
            and chk.complete(0)
            and is_admissible_path(np.concatenate([[us], chk.slice(0)[2]]), self.tau_p)
        ):
            self.nodes = 2
            pts, _, risk = chk.slice(0)
            dense = np.vstack([qs[None], pts])
            drisk = np.concatenate([[us], risk])
            vertex = np.zeros(len(dense), bool)
            vertex[[0, -1]] = True
            return dense, drisk, vertex, 2, [], 0
        attempts = 0
        while True:
            attempts += 1
            res = self._attempt(qs, us, qg, ug)
            if isinstance(res, str):
                if res == "stop":
                    return None, None, None, 0, self._last_trees, attempts
                if cfg.max_attempts is not None and attempts >= cfg.max_attempts:
                    return "budget", None, None, 0, self._last_trees, attempts
                continue
            dense, drisk, vertex, used = res
            return dense, drisk, vertex, used, self._last_trees, attempts

    def _attempt(self, qs, us, qg, ug):
        cfg = self.cfg
        cap = cfg.max_nodes + cfg.connect_max_points + 8
        ts = _Tree(qs, us, True, cap, self.ws if self.ws is not None else qs)
        tg = _Tree(qg, ug, False, cap, self.wg if self.wg is not None else qg)
        self.nodes += 2
        samplers = {}
        for t, focus in ((ts, qg), (tg, qs)):
            samplers[id(t)] = GoalBiasedSampler(
                self.ev,
                self.rng,
                focus,
                goal_bias=cfg.goal_bias,
                gaussian_fraction=cfg.gaussian_fraction,
                sigma=cfg.gaussian_sigma_rad,
                low=self.low,
                high=self.high,
                periodic=self.per,
                batch=cfg.sample_batch,
                tau=self.tau_p,
            )
        ta, tb = ts, tg
        budget_start = self.nodes - 2
        try:
            while True:
                if self.stop():
                    return "stop"
                if self.nodes - budget_start >= cfg.max_nodes:
                    return "budget"
                self.iterations += 1
                q_rand = samplers[id(ta)].next()
                joined = self._iterate(ta, tb, q_rand)
                if joined is not None:
                    return joined
                ta, tb = tb, ta
        finally:
            self._last_trees = [
                TreeData(t.q[: t.n].copy(), t.parent[: t.n].copy(), t.is_start) for t in (ts, tg)
            ]

    def _iterate(self, ta: _Tree, tb: _Tree, q_rand: NDArray):
        cfg = self.cfg
        per = self.per
        n = ta.n
        d_all = _diff(ta.q[:n], q_rand, per)
        dist = np.sqrt(np.einsum("ij,ij->i", d_all, d_all))
        i_near = int(np.argmin(dist))
        if dist[i_near] < 1e-9:
            return None
        step = min(1.0, cfg.range_rad / dist[i_near])
        q_new = _wrap(ta.q[i_near] + step * d_all[i_near], per)
        # candidate parents (RRT* choose-parent) or just the nearest node
        if cfg.rewire and n > 1:
            dn = np.linalg.norm(_diff(ta.q[:n], q_new, per), axis=1)
            order = np.argsort(dn)[: cfg.rewire_neighbors]
            cand = [int(i) for i in order if dn[i] <= cfg.rewire_radius_rad]
            if i_near not in cand:
                cand.insert(0, i_near)
        else:
            cand = [i_near]
        # the connection line from T_b's nearest node toward q_new (speculative)
        nb = tb.n
        db = _diff(tb.q[:nb], q_new, per)
        j_near = int(np.argmin(np.einsum("ij,ij->i", db, db)))
        # edges in tree order (escape ramps from the roots); the line in T_b's
        # tree order, which may also rise into q_new (an escape node of T_a)
        u0 = np.concatenate([ta.risk[cand], [tb.risk[j_near]]])
        margin = np.array([self._root_margin(ta, c) for c in cand] + [
            self._root_margin(tb, j_near)])  # fmt: skip
        rise = np.zeros(len(cand) + 1, bool)
        # q_new can be on T_a's escape ramp only if a parent candidate is
        rise[-1] = bool(np.any(ta.risk[cand] >= self.tau_p))
        a = np.vstack([ta.q[cand], tb.q[j_near][None]])
        b = np.repeat(q_new[None], len(cand) + 1, axis=0)
        caps = np.full(len(cand) + 1, _BIG, dtype=np.int64)
        caps[-1] = cfg.connect_max_points
        only = np.ones(len(cand) + 1, bool)
        only[-1] = False  # the line: T_b grows along its admissible part
        chk = self._check(a, b, u0, margin, rise=rise, max_points=caps, complete_only=only)
        # choose the parent
        best, best_cost, best_k = -1, math.inf, -1
        for k, c in enumerate(cand):
            if not chk.complete(k):
                continue
            _, _, rk = chk.slice(k)
            length = float(np.linalg.norm(_diff(ta.q[c], q_new, per)))
            cost = ta.cost[c] + _edge_cost(ta.risk[c], rk, length, self.lam)
            if cost < best_cost:
                best, best_cost, best_k = c, cost, k
        i_new = -1
        if best >= 0:
            w_new = ta.w[best] + _diff(ta.q[best], q_new, per)
            if not self._in_limits(w_new):
                best = -1
        if best >= 0:
            p, _, r = chk.slice(best_k)
            i_new = ta.add(q_new, best, best_cost, float(r[-1]), p, r, w_new)
            self.nodes += 1
            if cfg.rewire and len(cand) > 1:
                self._rewire(ta, i_new, [c for c in cand if c != best])
        return self._connect(ta, tb, i_new, j_near, q_new, chk, len(cand))

    def _rewire(self, t: _Tree, i_new: int, neigh: list[int]) -> None:
        per = self.per
        qn = t.q[i_new]
        lengths = np.linalg.norm(_diff(qn, t.q[neigh], per), axis=1)
        # a lower bound on the new cost (length only) filters hopeless neighbours
        anc = set(t.chain(i_new))
        cand = [
            c
            for c, ln in zip(neigh, lengths, strict=True)
            if t.cost[i_new] + ln < t.cost[c] and c not in anc
        ]
        if not cand:
            return
        a = np.repeat(qn[None], len(cand), axis=0)
        u0 = np.full(len(cand), t.risk[i_new])
        chk = self._check(a, t.q[cand], u0, self.margin, complete_only=True)
        for k, c in enumerate(cand):
            if not chk.complete(k):
                continue
            p, _, rk = chk.slice(k)
            length = float(np.linalg.norm(_diff(qn, t.q[c], per)))
            new_cost = t.cost[i_new] + _edge_cost(t.risk[i_new], rk, length, self.lam)
            w_c = t.w[i_new] + _diff(qn, t.q[c], per)
            if self.limits is not None and not np.allclose(w_c, t.w[c], atol=1e-9):
                continue  # would re-wind the subtree by 2π
            if new_cost < t.cost[c] - 1e-12:
                sub = t.descendants(c)
                t.cost[sub] += new_cost - t.cost[c]
                t.parent[c] = i_new
                t.edge_pts[c] = p
                t.edge_risk[c] = rk

    def _connect(self, ta, tb, i_new, j_near, q_new, chk: SegmentCheck, e: int):
        """Advance ``tb`` from node ``j_near`` along the checked line toward ``q_new``."""
        cfg = self.cfg
        per = self.per
        pts, free, risk = chk.slice(e)
        n_pts = len(pts)
        m_full = int(chk.m[e])
        reached_end = n_pts == m_full  # the line was not truncated
        d_line = _diff(tb.q[j_near], q_new, per)
        # the line, in T_b's tree order, may end on a rise into q_new: that is
        # T_a's escape ramp read backwards, so the joined path is valid. The
        # joint limits (and an exact goal) are checked on the unwrapped values.
        joined = i_new >= 0 and reached_end and chk.prefix[e] == n_pts
        if joined and self._join_ok(ta, i_new, tb, j_near, d_line):
            return self._assemble(ta, i_new, tb, j_near, pts, risk)
        # T_b grows along the part it may own (no rise: tree order escapes only)
        u0 = float(tb.risk[j_near])
        if u0 < self.tau_p:
            # strict: cut at the first collision or known U >= τ_p (NaN = not evaluated)
            hot = np.flatnonzero(~free | (risk >= self.tau_p))
            cut = int(hot[0]) if len(hot) else n_pts
            known = np.flatnonzero(~np.isnan(risk[:cut]))
            k_ok = int(known[-1]) + 1 if len(known) else 0
        else:
            k_ok = admissible_prefix(free, risk, u0, self.tau_p)
        if i_new >= 0 and reached_end and k_ok == n_pts:
            k_ok -= 1  # q_new already belongs to ta
        if k_ok <= 0:
            return None
        full_len = float(np.linalg.norm(_diff(tb.q[j_near], q_new, per)))
        step_len = full_len / m_full  # arc length between checked points
        every = max(1, int(cfg.range_rad / max(step_len, 1e-12)))
        # nodes sit on points whose risk is known, about every range_rad
        known = np.flatnonzero(~np.isnan(risk[:k_ok]))
        if len(known) == 0:
            return None
        marks, nxt = [], every - 1
        for k in known:
            if k >= nxt:
                marks.append(int(k))
                nxt = k + every
        if not marks or marks[-1] != known[-1]:
            marks.append(int(known[-1]))
        parent, last = j_near, -1
        for k in marks:
            lo = last + 1
            seg_pts, seg_risk = pts[lo : k + 1], risk[lo : k + 1]
            cost = tb.cost[parent] + _edge_cost(
                tb.risk[parent], seg_risk, step_len * (k - last), self.lam
            )
            w = tb.w[j_near] + d_line * ((k + 1) / m_full)
            if not self._in_limits(w):
                break
            parent = tb.add(pts[k], parent, cost, float(risk[k]), seg_pts, seg_risk, w)
            self.nodes += 1
            last = k
        return None

    def _join_ok(self, ta, i_new, tb, j_near, d_line) -> bool:
        """The joined path keeps the joint limits (and meets the exact goal when asked)."""
        if self.limits is None:
            return True
        w_line_end = tb.w[j_near] + d_line  # q_new's unwrapped value seen from T_b
        if ta.is_start:
            delta = ta.w[i_new] - w_line_end  # goal-tree values -> start coordinates
            chain, tg = tb.chain(j_near), tb
        else:
            delta = w_line_end - ta.w[i_new]
            chain, tg = ta.chain(i_new), ta
        turns = np.round(delta / TWO_PI)
        if self.exact and np.any(turns != 0):
            return False
        w = tg.w[chain] + TWO_PI * turns
        lo, hi = self.limits
        return bool(np.all(w >= lo - 1e-9) and np.all(w <= hi + 1e-9))

    def _assemble(self, ta, i_new, tb, j_near, line_pts, line_risk):
        """Dense path start → goal through the joining line."""
        ts, tg = (ta, tb) if ta.is_start else (tb, ta)
        i_s, i_g = (i_new, j_near) if ta.is_start else (j_near, i_new)
        pts_list, risk_list, vert_list = [], [], []
        chain_s = ts.chain(i_s)[::-1]
        pts_list.append(ts.q[chain_s[0]][None])
        risk_list.append([ts.risk[chain_s[0]]])
        vert_list.append([True])
        for node in chain_s[1:]:
            p, r = ts.edge_pts[node], ts.edge_risk[node]
            pts_list.append(p)
            risk_list.append(r)
            vert_list.append(np.r_[np.zeros(len(p) - 1, bool), True])
        if ta.is_start:
            # the line was checked from the goal tree (tb.q[j_near]) toward q_new
            p = np.vstack([line_pts[:-1][::-1], tg.q[i_g][None]])
            r = np.concatenate([line_risk[:-1][::-1], [tg.risk[i_g]]])
        else:
            p, r = line_pts, line_risk
        pts_list.append(p)
        risk_list.append(r)
        vert_list.append(np.r_[np.zeros(len(p) - 1, bool), True])
        chain_g = tg.chain(i_g)
        for node in chain_g[:-1]:
            par = int(tg.parent[node])
            ep, er = tg.edge_pts[node], tg.edge_risk[node]
            p = np.vstack([ep[:-1][::-1], tg.q[par][None]])
            r = np.concatenate([er[:-1][::-1], [tg.risk[par]]])
            pts_list.append(p)
            risk_list.append(r)
            vert_list.append(np.r_[np.zeros(len(p) - 1, bool), True])
        dense = np.vstack(pts_list)
        drisk = np.concatenate([np.asarray(x, dtype=np.float64) for x in risk_list])
        vertex = np.concatenate([np.asarray(x, dtype=bool) for x in vert_list])
        return dense, drisk, vertex, len(chain_s) + len(chain_g)

    # -- smoothing -----------------------------------------------------------
    def _shortcut_pairs(self, dense, drisk, vertex, arc, rnd):
        cfg = self.cfg
        rng = self.rng
        m = len(dense)
        vidx = np.flatnonzero(vertex)
        pairs: set[tuple[int, int]] = set()
        if rnd == 0:
            # string pulling: every vertex pair that skips a vertex, longest first
            vp = [(int(vidx[i]), int(vidx[j])) for i in range(len(vidx))
                  for j in range(i + 2, len(vidx))]  # fmt: skip
            vp.sort(key=lambda p: -(arc[p[1]] - arc[p[0]]))
            pairs.update(vp[: cfg.shortcut_candidates])
        # random points along the path; a shortcut must skip a corner (an
        # interior vertex), else it lies on one straight edge and saves nothing
        inner = vidx[1:-1]
        if len(inner) == 0:
            return sorted(pairs)
        if len(pairs) >= cfg.shortcut_candidates:
            return sorted(pairs)
        known = np.flatnonzero(~np.isnan(drisk))  # shortcut ends need a known risk
        # all 8 x candidates tries drawn at once, taken in draw order
        n_try = 8 * cfg.shortcut_candidates
        s = np.sort(rng.random((n_try, 2)), axis=1) * arc[-1]
        ab = np.minimum(np.searchsorted(arc, s), m - 1)
        a = known[np.maximum(0, np.searchsorted(known, ab[:, 0], side="right") - 1)]
        b = known[np.minimum(len(known) - 1, np.searchsorted(known, ab[:, 1]))]
        k = np.searchsorted(inner, a, side="right")
        ok = (b - a >= 2) & (k < len(inner))
        ok &= inner[np.minimum(k, len(inner) - 1)] < b
        for x, y in zip(a[ok].tolist(), b[ok].tolist(), strict=True):
            if len(pairs) >= cfg.shortcut_candidates:
                break
            pairs.add((x, y))
        return sorted(pairs)

    def _complete(self, chosen: list, drisk: NDArray) -> list:
        """The chosen shortcuts with every skipped risk evaluated; those that then fail dropped.

        One batched call for all of them. Used when a coarse-checked shortcut
        was found to graze U = τ between its checked points (see ``_plan``).
        """
        gaps = [np.flatnonzero(np.isnan(c[4])) for c in chosen]
        if sum(len(g) for g in gaps):
            u = self.ev.risk(np.vstack([c[3][g] for c, g in zip(chosen, gaps, strict=True)]))
            pos = 0
            for c, g in zip(chosen, gaps, strict=True):
                c[4][g] = u[pos : pos + len(g)]
                pos += len(g)
        keep = []
        for c in chosen:
            _, a, b, _, r = c
            seq = np.concatenate([drisk[: a + 1], r[:-1], drisk[b:]])
            if is_admissible_path(seq[~np.isnan(seq)], self.tau_p):
                keep.append(c)
        return keep

    def smooth(self, dense: NDArray, drisk: NDArray, vertex: NDArray):
        cfg = self.cfg
        per = self.per
        idle = 0  # rounds in a row that shortened the path by less than 0.5 %
        for rnd in range(cfg.smoothing_rounds):
            if self.stop() or len(dense) < 3 or int(vertex.sum()) < 3 or idle >= 2:
                break
            steps = _diff(dense[:-1], dense[1:], per)
            if self.limits is not None:
                # unwrapped path: a shortcut must keep every joint's winding
                wd = np.vstack([self.ws, self.ws + np.cumsum(steps, axis=0)])
            seg = np.linalg.norm(steps, axis=1)
            arc = np.concatenate([[0.0], np.cumsum(seg)])
            if arc[-1] <= 1e-9:
                break
            pairs = self._shortcut_pairs(dense, drisk, vertex, arc, rnd)
            if not pairs:
                continue
            ia = np.array([p[0] for p in pairs])
            ib = np.array([p[1] for p in pairs])
            # drop, before checking, the shortcuts that would be rejected anyway:
            # too little saved, or a joint's winding changed (unwrapped path)
            d_ab = _diff(dense[ia], dense[ib], per)
            keep = (arc[ib] - arc[ia]) - np.linalg.norm(d_ab, axis=1) > _MIN_SAVED * arc[-1]
            if self.limits is not None:
                keep &= np.all(np.isclose(wd[ia] + d_ab, wd[ib], atol=1e-9), axis=1)
            if not keep.any():
                idle += 1
                continue
            pairs = [p for p, k in zip(pairs, keep.tolist(), strict=True) if k]
            ia, ib = ia[keep], ib[keep]
            saved_all = (arc[ib] - arc[ia]) - np.linalg.norm(d_ab[keep], axis=1)
            u0 = drisk[ia]
            last = len(dense) - 1
            m_a = [self.m_start if a == 0 else self.margin for a, _ in pairs]
            m_b = [self.m_goal if b == last else self.margin for _, b in pairs]
            margin = np.minimum(m_a, m_b)
            # an approach ramp only where the shortcut ends on one (near the goal)
            rise = drisk[ib] >= self.tau_p
            chk = self._check(dense[ia], dense[ib], u0, margin, rise=rise, complete_only=True)
            good = []
            # a path whose known risks all stay below tau_p obeys the ramp rule trivially
            path_low = not bool(np.nanmax(drisk) >= self.tau_p)
            for k, (a, b) in enumerate(pairs):
                if not chk.complete(k):
                    continue
                saved = float(saved_all[k])  # (winding was checked before: keep)
                if saved <= 1e-6:
                    continue
                p, _, r = chk.slice(k)
                # the ramps are a property of the whole path: check it with the shortcut
                # (on the points whose risk is known; the rest is checked at the end)
                if path_low and not bool(np.nanmax(r, initial=-np.inf) >= self.tau_p):
                    good.append((saved, a, b, p, r))
                    continue
                seq = np.concatenate([drisk[: a + 1], r[:-1], drisk[b:]])
                if is_admissible_path(seq[~np.isnan(seq)], self.tau_p):
                    good.append((saved, a, b, p, r))
            if not good:
                idle += 1
                continue
            good.sort(key=lambda g: -g[0])
            chosen = []
            for g in good:
                if all(g[2] <= c[1] or g[1] >= c[2] for c in chosen):
                    chosen.append(g)
            chosen.sort(key=lambda g: g[1])
            if self.verify_shortcuts:
                chosen = self._complete(chosen, drisk)
                if not chosen:
                    idle += 1
                    continue
            idle = idle + 1 if sum(c[0] for c in chosen) < 0.005 * arc[-1] else 0
            new_pts, new_risk, new_vert = [], [], []
            cur = 0
            for _, a, b, p, r in chosen:
                new_pts.append(dense[cur : a + 1])
                new_risk.append(drisk[cur : a + 1])
                v = vertex[cur : a + 1].copy()
                v[0] |= cur > 0  # the previous shortcut's end is a corner
                v[-1] = True
                new_vert.append(v)
                new_pts.append(p[:-1])
                new_risk.append(r[:-1])
                new_vert.append(np.zeros(len(p) - 1, bool))
                cur = b
            new_pts.append(dense[cur:])
            new_risk.append(drisk[cur:])
            v = vertex[cur:].copy()
            v[0] = True
            new_vert.append(v)
            dense = np.vstack(new_pts)
            drisk = np.concatenate(new_risk)
            vertex = np.concatenate(new_vert)
        return dense, drisk, vertex


def _check_gaps(evaluator, dense: NDArray, drisk: NDArray, tau_p: float):
    """Evaluate the risk the coarse checks skipped; ``(dense, drisk, admissible)``."""
    gap = np.flatnonzero(np.isnan(drisk))
    if len(gap):
        drisk = drisk.copy()
        drisk[gap] = evaluator.risk(dense[gap])
    return dense, drisk, is_admissible_path(drisk, tau_p)


def _dense_cost(dense: NDArray, drisk: NDArray, per: NDArray, lam: float) -> tuple[float, float]:
    seg = np.linalg.norm(_diff(dense[:-1], dense[1:], per), axis=1)
    length = float(seg.sum())
    if lam == 0.0 or len(dense) < 2:
        return length, length
    integral = float((0.5 * (drisk[:-1] + drisk[1:]) * seg).sum())
    return length, length + lam * integral


@contextmanager
def kernel_threads(n: int | None):
    """Run the block with ``n`` numba threads in this thread (None: unchanged)."""
    if n is None:
        yield
        return
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency
        yield
        return
    old = numba.get_num_threads()
    numba.set_num_threads(min(int(n), numba.config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(old)


def plan_arrtstar(
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    evaluator: StateEvaluator,
    resolution: EdgeResolution,
    config: ARRTstarConfig,
    *,
    rng: np.random.Generator,
    stop: Callable[[], bool],
    low: NDArray[np.float64],
    high: NDArray[np.float64],
    limits: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> CoreResult:
    """Run A-RRT* from ``start (dim,)`` to ``goal (dim,)`` (see the module notes).

    Parameters
    ----------
    start, goal : (dim,) array
        Configurations (rad); periodic joints are wrapped first.
    evaluator : StateEvaluator
        Batched collision + risk.
    resolution : EdgeResolution
        Edge checking resolution.
    config : ARRTstarConfig
    rng : numpy.random.Generator
        All randomness comes from here.
    stop : callable
        Returns True when the planner must stop (time cap).
    low, high : (dim,) array
        Sampling bounds (rad).
    limits : (lower, upper) of (dim,) arrays, optional
        Joint limits of the *unwrapped* motion (rad, e.g. the URDF's ±2π).
        With them ``start`` and ``goal`` are real joint values (any branch),
        both trees track their nodes' unwrapped values from them, every node
        stays inside the limits, and with ``config.exact_goal`` the path
        unwraps from ``start`` to exactly ``goal``. Without them (OMPL's SO2
        space) the goal is reached modulo 2π.

    Returns
    -------
    CoreResult
        ``path`` is wrapped (``[-π, π)`` on periodic joints).
    """
    with kernel_threads(config.kernel_threads):
        return _plan(start, goal, evaluator, resolution, config, rng, stop, low, high, limits)


def _plan(start, goal, evaluator, resolution, config, rng, stop, low, high, limits) -> CoreResult:
    per = evaluator.periodic
    qs = _wrap(np.asarray(start, dtype=np.float64), per)
    qg = _wrap(np.asarray(goal, dtype=np.float64), per)
    tau = float(config.tau) if config.tau is not None else evaluator.tau
    free, risk = evaluator.evaluate(np.vstack([qs, qg]), risk_where_colliding=True)
    if not free[0]:
        return CoreResult(PlanStatus.INVALID_START, "start is in collision or outside the bounds")
    if not free[1]:
        return CoreResult(PlanStatus.INVALID_GOAL, "goal is in collision or outside the bounds")
    if not math.isfinite(risk[0]):
        return CoreResult(
            PlanStatus.INVALID_START, "start risk is not finite (the person is unknown: hold)"
        )
    if not risk[1] < tau:
        return CoreResult(
            PlanStatus.INVALID_GOAL, f"goal is unsafe: U = {risk[1]:.3g} >= tau = {tau:g}"
        )
    if risk[0] >= tau and not config.escape:
        return CoreResult(
            PlanStatus.INVALID_START,
            f"start is unsafe: U = {risk[0]:.3g} >= tau = {tau:g} (escape disabled)",
        )
    pl = _Planner(evaluator, resolution, config, rng, stop, low, high, tau)
    pl.fine = config.risk_stride <= 1
    if limits is not None:
        pl.limits = (
            np.asarray(limits[0], dtype=np.float64),
            np.asarray(limits[1], dtype=np.float64),
        )
        pl.ws = np.asarray(start, dtype=np.float64).copy()
        pl.wg = np.asarray(goal, dtype=np.float64).copy()
        pl.exact = bool(config.exact_goal)
        if not (pl._in_limits(pl.ws)):
            return CoreResult(PlanStatus.INVALID_START, "start is outside the joint limits")
        if not (pl._in_limits(pl.wg)):
            return CoreResult(PlanStatus.INVALID_GOAL, "goal is outside the joint limits")
    if pl.margin > 0.0:
        d_root = np.asarray(evaluator.checker.distance(np.vstack([qs, qg])))
        pl.m_start = pl.margin if d_root[0] > pl.margin else 0.0
        pl.m_goal = pl.margin if d_root[1] > pl.margin else 0.0
    t_search = t_smooth = 0.0
    raw_length = math.nan
    while True:
        ta = time.perf_counter()
        dense, drisk, vertex, used, trees, attempts = pl.search(
            qs, float(risk[0]), qg, float(risk[1])
        )
        tb = time.perf_counter()
        t_search += tb - ta
        if dense is None or isinstance(dense, str):
            why = (
                f"no path within the time limit ({pl.nodes} nodes, {attempts} attempt(s))"
                if dense is None
                else f"node budget spent: {attempts} attempt(s) x {config.max_nodes} nodes"
            )
            return CoreResult(
                PlanStatus.TIMEOUT,
                why,
                nodes_explored=pl.nodes,
                attempts=attempts,
                iterations=pl.iterations,
                time_search_s=t_search,
                time_smooth_s=t_smooth,
                trees=trees,
            )
        raw_length, _ = _dense_cost(dense, _fill_nan(float(drisk[0]), drisk), per, pl.lam)
        raw = (dense, drisk, vertex)
        if config.smoothing:
            dense, drisk, vertex = pl.smooth(dense, drisk, vertex)
        # the coarse checks skipped the risk of some points: check them now
        dense, drisk, ok = _check_gaps(evaluator, dense, drisk, pl.tau_p)
        if not ok and not pl.fine and config.smoothing:
            # a shortcut grazed U = tau between its coarse points: if the tree's own
            # path holds, smooth it again with every shortcut point checked (far
            # cheaper than searching again)
            r_dense, r_drisk, r_ok = _check_gaps(evaluator, raw[0], raw[1], pl.tau_p)
            if r_ok:
                logger.debug("A-RRT*: a coarse-checked shortcut grazes U = tau; re-smoothing")
                pl.verify_shortcuts = True
                dense, drisk, vertex = pl.smooth(r_dense, r_drisk, raw[2])
                pl.verify_shortcuts = False
                dense, drisk, ok = _check_gaps(evaluator, dense, drisk, pl.tau_p)
                if not ok:  # pragma: no cover - every shortcut point was checked
                    raise RuntimeError("A-RRT*: a fully checked shortcut failed its final check")
        t_smooth += time.perf_counter() - tb
        if ok:
            break
        if pl.fine:  # pragma: no cover - fine checks are exact at the resolution
            raise RuntimeError("A-RRT*: a fully checked path failed its final check")
        logger.debug("A-RRT*: the coarse-checked path grazes U = tau; replanning with fine checks")
        pl.fine = True
    length, cost = _dense_cost(dense, drisk, per, pl.lam)
    return CoreResult(
        PlanStatus.EXACT_SOLUTION,
        "",
        path=dense[vertex].copy(),
        dense=dense,
        dense_risk=drisk,
        nodes_explored=pl.nodes,
        nodes_used=used,
        attempts=attempts,
        iterations=pl.iterations,
        raw_length=raw_length,
        length=length,
        cost=cost,
        time_search_s=t_search,
        time_smooth_s=t_smooth,
        refined=pl.fine and config.risk_stride > 1,
        trees=trees,
    )
