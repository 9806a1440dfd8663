"""``GaussianGoalSampler``: an OMPL valid-state sampler with Gaussian goal bias and APF pruning.

Register it with ``si.setValidStateSamplerAllocator(GaussianGoalSampler.allocator(vc, goal))``;
planners that draw *valid* samples (PRM, the ``ValidStateSampler`` users)
then sample 10 % exactly at the goal, a Gaussian cloud around it and
uniform states otherwise, never returning a state in collision or with
``U >= τ``. Candidates are checked a batch at a time
(:class:`~hrc_ompl.planners.sampling.GoalBiasedSampler`).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from ompl import base as ob
from ompl import util as ou

from hrc_ompl.errors import InputError
from hrc_ompl.planners.config import ARRTstarConfig
from hrc_ompl.planners.sampling import GoalBiasedSampler
from hrc_ompl.validity import ApfValidityChecker

__all__ = ["GaussianGoalSampler"]


class GaussianGoalSampler(ob.ValidStateSampler):
    """Goal-biased Gaussian valid-state sampler (APF-pruned).

    Parameters
    ----------
    si : ompl.base.SpaceInformation
    validity : ApfValidityChecker
        Batched collision + risk used to reject candidates.
    goal : (6,) array
        The focus of the Gaussian (rad).
    config : ARRTstarConfig, optional
        ``goal_bias``, ``gaussian_fraction``, ``gaussian_sigma_rad``,
        ``sample_batch`` and ``seed`` are used.
    """

    def __init__(
        self,
        si: ob.SpaceInformation,
        validity: ApfValidityChecker,
        goal: ArrayLike,
        config: ARRTstarConfig | None = None,
    ) -> None:
        super().__init__(si)
        if not isinstance(validity, ApfValidityChecker):
            raise InputError(
                f"validity must be an ApfValidityChecker, got {type(validity).__name__}"
            )
        self.setName("gaussian_goal")
        cfg = config or ARRTstarConfig()
        self.config = cfg
        self.space = validity.space
        self.validity = validity
        seed = cfg.seed if cfg.seed is not None else ou.RNG().uniformInt(0, 2**31 - 2)
        self.rng = np.random.default_rng(seed)
        g = np.asarray(goal, dtype=np.float64).reshape(self.space.dimension)
        self.stream = GoalBiasedSampler(
            validity.evaluator,
            self.rng,
            self.space.canonical(g),
            goal_bias=cfg.goal_bias,
            gaussian_fraction=cfg.gaussian_fraction,
            sigma=cfg.gaussian_sigma_rad,
            low=self.space.bounds_low,
            high=self.space.bounds_high,
            periodic=self.space.periodic,
            batch=cfg.sample_batch,
        )

    @classmethod
    def allocator(cls, validity: ApfValidityChecker, goal: ArrayLike, config=None):
        """An allocator ``si -> sampler`` for ``si.setValidStateSamplerAllocator``."""
        goal = np.asarray(goal, dtype=np.float64).copy()

        def alloc(si):
            return cls(si, validity, goal, config)

        return alloc

    # -- batched API ---------------------------------------------------------
    def sample_batch(self, n: int) -> np.ndarray:
        """``(n, 6)`` accepted samples."""
        return np.array([self.stream.next() for _ in range(int(n))])

    # -- OMPL virtuals -------------------------------------------------------
    def sample(self, state: ob.State) -> bool:
        self.space.set_state(state, self.stream.next())
        return True

    def sampleNear(self, state: ob.State, near: ob.State, distance: float) -> bool:
        """A valid state uniformly within ``distance`` (per joint) of ``near``."""
        c = self.space.state_to_array(near)
        ev = self.validity.evaluator
        for _ in range(max(1, self.getNrAttempts() // self.config.sample_batch + 1)):
            cand = c + self.rng.uniform(-distance, distance, (self.config.sample_batch, len(c)))
            cand = self.space.canonical(cand)
            ok = ev.is_valid(cand)
            if ok.any():
                self.space.set_state(state, cand[int(np.argmax(ok))])
                return True
        return False

    @property
    def acceptance_rate(self) -> float:
        """Fraction of candidates accepted so far (nan before any)."""
        s = self.stream
        return (s.drawn - s.rejected) / s.drawn if s.drawn else math.nan
