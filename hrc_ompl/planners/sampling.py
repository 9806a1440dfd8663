"""Gaussian goal-biased sampling with APF pruning, in numpy (no OMPL).

A sample is, independently,

- the focus configuration itself with probability ``goal_bias`` (10 %),
- ``focus + N(0, σ²)`` per joint with probability ``gaussian_fraction``
  (periodic joints wrapped, bounded joints clipped),
- uniform over the space otherwise,

and candidates in collision or with ``U >= τ`` are rejected (APF pruning),
in one batched evaluation per ``batch`` candidates.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = ["GoalBiasedSampler", "goal_biased_candidates"]

TWO_PI = 2.0 * math.pi


def goal_biased_candidates(
    rng: np.random.Generator,
    n: int,
    focus: NDArray[np.float64],
    *,
    goal_bias: float,
    gaussian_fraction: float,
    sigma: float,
    low: NDArray[np.float64],
    high: NDArray[np.float64],
    periodic: NDArray[np.bool_],
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """``(n, dim)`` raw candidates and a flag ``(n,)`` marking exact-focus ones."""
    dim = len(focus)
    u = rng.random(n)
    exact = u < goal_bias
    gauss = (~exact) & (u < goal_bias + gaussian_fraction)
    out = rng.uniform(low, high, size=(n, dim))
    if gauss.any():
        g = focus + sigma * rng.standard_normal((int(gauss.sum()), dim))
        g = np.where(periodic, np.mod(g + math.pi, TWO_PI) - math.pi, np.clip(g, low, high))
        out[gauss] = g
    out[exact] = focus
    return out, exact


class GoalBiasedSampler:
    """A stream of APF-pruned, goal-biased samples around a focus configuration.

    Parameters
    ----------
    evaluator : StateEvaluator
        Batched ``(free, U)`` of configurations.
    rng : numpy.random.Generator
    focus : (dim,) array
        The configuration to bias toward (the goal, or the other tree's root).
    goal_bias, gaussian_fraction, sigma : float
        Mixture settings (see the module notes).
    low, high : (dim,) array
        Sampling bounds (rad).
    periodic : (dim,) bool
    batch : int
        Candidates per batched evaluation.
    tau : float, optional
        Threshold (default the evaluator's τ).
    """

    def __init__(
        self,
        evaluator,
        rng: np.random.Generator,
        focus,
        *,
        goal_bias: float,
        gaussian_fraction: float,
        sigma: float,
        low,
        high,
        periodic,
        batch: int = 32,
        tau: float | None = None,
    ) -> None:
        self.evaluator = evaluator
        self.rng = rng
        self.focus = np.asarray(focus, dtype=np.float64).copy()
        self.goal_bias = float(goal_bias)
        self.gaussian_fraction = float(gaussian_fraction)
        self.sigma = float(sigma)
        self.low = np.asarray(low, dtype=np.float64)
        self.high = np.asarray(high, dtype=np.float64)
        self.periodic = np.asarray(periodic, dtype=bool)
        self.batch = int(batch)
        self.tau = evaluator.tau if tau is None else float(tau)
        self._queue: list[NDArray[np.float64]] = []
        self.drawn = 0
        self.rejected = 0

    def _refill(self) -> None:
        cand, exact = goal_biased_candidates(
            self.rng,
            self.batch,
            self.focus,
            goal_bias=self.goal_bias,
            gaussian_fraction=self.gaussian_fraction,
            sigma=self.sigma,
            low=self.low,
            high=self.high,
            periodic=self.periodic,
        )
        keep = exact.copy()
        test = ~exact
        if test.any():
            free, risk = self.evaluator.evaluate(cand[test])
            keep[test] = free & (risk < self.tau)
        self.drawn += self.batch
        self.rejected += int((~keep).sum())
        # reversed so that pop() returns them in drawing order
        self._queue = list(cand[keep][::-1])

    def next(self) -> NDArray[np.float64]:
        """The next accepted sample ``(dim,)`` (refills in batches)."""
        for _ in range(1000):
            if self._queue:
                return self._queue.pop()
            self._refill()
        return self.focus.copy()  # pragma: no cover - everything rejected 1000 times
