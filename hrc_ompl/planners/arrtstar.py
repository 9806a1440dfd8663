"""``ARRTstar``: A-RRT* as an :class:`ompl.base.Planner` (runs in SimpleSetup and Benchmark).

The planner reads its problem from OMPL (start and goal through the
planner input states, the validity checker and motion validator from the
SpaceInformation, λ_H from an :class:`~hrc_ompl.objectives.ApfPathObjective`
when one is set) and hands the search to the batched numpy core
(:func:`hrc_ompl.planners.core.plan_arrtstar`). With an
:class:`~hrc_ompl.validity.ApfValidityChecker` no state is checked through a
per-state Python callback; with any other checker it falls back to
``si.isValid`` per state (slow, no risk values, no escape rule).

Settings, OMPL style: ``setRange``/``getRange``, ``setGoalBias``,
``setGaussianSigma``, ``setRewireRadius``, ``setRewire``, ``setTau``,
``setMaxNodes``, ``setSeed`` (and ``params()``-like access through
:meth:`ARRTstar.parameters` / :meth:`ARRTstar.setParameter`); the frozen
:class:`ARRTstarConfig` is :attr:`ARRTstar.config`.

Statistics of the last solve: :attr:`nodes_explored`, :attr:`nodes_used`,
:attr:`last_result` (timings, attempts, raw and smoothed length).

``ompl`` 2.0 wheel notes (measured): ``params()`` and ``getSpecs()`` have no
Python type, so settings cannot be declared as OMPL ``ParamSet`` entries;
a Python override of ``getPlannerData`` aborts when C++ calls it (the
``PlannerData&`` argument cannot be passed), so C++ callers
(``SimpleSetup.getPlannerData``, ``Benchmark``) get OMPL's base
implementation while Python callers of ``planner.getPlannerData(pd)`` get
both trees. The Benchmark's post-run hook receives a *copy* of the run's
properties, so A-RRT*'s tree sizes cannot be written into OMPL's log either
("graph states" stays 0 for it): read :attr:`ARRTstar.nodes_explored` in the
hook instead (``hrc-ompl bench planners`` does, into its ``runs.json``).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from contextlib import contextmanager

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from hrc_ompl.errors import InputError
from hrc_ompl.planners.api import resolution_for
from hrc_ompl.planners.config import ARRTstarConfig, PlanStatus
from hrc_ompl.planners.core import CoreResult, plan_arrtstar
from hrc_ompl.spaces import JointStateSpace, ompl_logging
from hrc_ompl.validity import ApfValidityChecker, BatchedMotionValidator, StateEvaluator

__all__ = ["ARRTstar"]

logger = logging.getLogger(__name__)

_OMPL_STATUS = {
    PlanStatus.EXACT_SOLUTION: ob.PlannerStatus.EXACT_SOLUTION,
    PlanStatus.TIMEOUT: ob.PlannerStatus.TIMEOUT,
    PlanStatus.INVALID_START: ob.PlannerStatus.INVALID_START,
    PlanStatus.INVALID_GOAL: ob.PlannerStatus.INVALID_GOAL,
}

#: OMPL-style parameter name -> ARRTstarConfig field.
PARAMETERS = {
    "range": "range_rad",
    "goal_bias": "goal_bias",
    "gaussian_sigma": "gaussian_sigma_rad",
    "gaussian_fraction": "gaussian_fraction",
    "rewire": "rewire",
    "rewire_radius": "rewire_radius_rad",
    "tau": "tau",
    "max_nodes": "max_nodes",
    "max_attempts": "max_attempts",
    "smoothing": "smoothing",
    "seed": "seed",
}

_BASE_GET_PLANNER_DATA = ob.Planner.getPlannerData


class _PlannerDataSlot:
    """``getPlannerData``: both trees for Python callers, OMPL's base for C++ callers.

    nanobind's trampoline looks the override up on the instance once and
    caches the answer. During :meth:`ARRTstar._prime` the lookup sees the
    bound base method (a nanobind function), so C++ keeps calling the base
    implementation; afterwards Python attribute access returns the filler.
    """

    def __get__(self, inst, owner=None):
        if inst is None:
            return _BASE_GET_PLANNER_DATA
        if inst.__dict__.get("_priming", False):
            return _BASE_GET_PLANNER_DATA.__get__(inst, owner)
        return inst.fill_planner_data


class _PerStateEvaluator(StateEvaluator):
    """Fallback for a foreign validity checker: ``si.isValid`` per state, no risk."""

    def __init__(self, si: ob.SpaceInformation, space: JointStateSpace) -> None:  # noqa: D107
        self._si = si
        self._space = space
        self._state = si.allocState()
        self.periodic = space.periodic
        self.dim = space.dimension
        self.field = None
        self._tau_override = math.inf
        self.n_states = 0
        self.n_calls = 0

    def evaluate(self, q, *, risk_where_colliding: bool = False):
        q = np.atleast_2d(np.asarray(q, dtype=np.float64))
        self.n_calls += 1
        self.n_states += len(q)
        free = np.empty(len(q), dtype=bool)
        for k, row in enumerate(q):
            self._space.set_state(self._state, row)
            free[k] = self._si.isValid(self._state)
        return free, np.where(free, 0.0, math.inf)


class ARRTstar(ob.Planner):
    """A-RRT*: APF-guided bidirectional RRT* with batched checks (an OMPL planner).

    Parameters
    ----------
    si : ompl.base.SpaceInformation
        Of a :class:`~hrc_ompl.spaces.JointStateSpace`.
    config : ARRTstarConfig, optional
        Settings (defaults: the paper's operating point).
    name : str
        Planner name in OMPL output and benchmark logs.

    Notes
    -----
    Each :meth:`solve` plans from scratch (new trees); the time cap is the
    termination condition. Reports EXACT_SOLUTION, TIMEOUT, INVALID_START
    (collision, or ``U >= τ`` with escape disabled) or INVALID_GOAL
    (collision or ``U >= τ``).
    """

    getPlannerData = _PlannerDataSlot()

    def __init__(
        self, si: ob.SpaceInformation, config: ARRTstarConfig | None = None, name: str = "ARRTstar"
    ) -> None:
        super().__init__(si, name)
        space = si.getStateSpace()
        if not isinstance(space, JointStateSpace):
            raise InputError(
                "ARRTstar needs a JointStateSpace (hrc_ompl.spaces.make_ur16e_space), "
                f"got {type(space).__name__}"
            )
        self._space = space
        self._config = config or ARRTstarConfig()
        if not isinstance(self._config, ARRTstarConfig):
            raise InputError(f"config must be an ARRTstarConfig, got {type(config).__name__}")
        self._last: CoreResult | None = None
        self._prime(si)

    def _prime(self, si: ob.SpaceInformation) -> None:
        self._priming = True
        try:
            tmp = og.SimpleSetup(si)
            tmp.setPlanner(self)
            tmp.getPlannerData(ob.PlannerData(si))
            del tmp
        finally:
            self._priming = False

    # -- settings ------------------------------------------------------------
    @property
    def config(self) -> ARRTstarConfig:
        """The current settings (a frozen dataclass; use the setters to change)."""
        return self._config

    @config.setter
    def config(self, value: ARRTstarConfig) -> None:
        if not isinstance(value, ARRTstarConfig):
            raise InputError(f"config must be an ARRTstarConfig, got {type(value).__name__}")
        self._config = value

    def _set(self, **kw) -> None:
        self._config = dataclasses.replace(self._config, **kw)

    def parameters(self) -> dict[str, object]:
        """OMPL-style parameter names and values (what ``params()`` would declare)."""
        return {k: getattr(self._config, f) for k, f in PARAMETERS.items()}

    def setParameter(self, name: str, value) -> None:
        """Set a parameter by its OMPL-style name (see :meth:`parameters`)."""
        if name not in PARAMETERS:
            raise InputError(f"unknown ARRTstar parameter {name!r}; known: {sorted(PARAMETERS)}")
        self._set(**{PARAMETERS[name]: value})

    def setRange(self, distance: float) -> None:
        """Steering step Δ (rad)."""
        self._set(range_rad=float(distance))

    def getRange(self) -> float:
        return self._config.range_rad

    def setGoalBias(self, bias: float) -> None:
        """Probability of an exact-goal sample (0..1)."""
        self._set(goal_bias=float(bias))

    def getGoalBias(self) -> float:
        return self._config.goal_bias

    def setGaussianSigma(self, sigma: float) -> None:
        """Standard deviation of the Gaussian goal samples (rad)."""
        self._set(gaussian_sigma_rad=float(sigma))

    def getGaussianSigma(self) -> float:
        return self._config.gaussian_sigma_rad

    def setRewireRadius(self, radius: float) -> None:
        """Neighbourhood radius for rewiring (rad)."""
        self._set(rewire_radius_rad=float(radius))

    def getRewireRadius(self) -> float:
        return self._config.rewire_radius_rad

    def setRewire(self, on: bool) -> None:
        """Enable RRT*-style rewiring."""
        self._set(rewire=bool(on))

    def getRewire(self) -> bool:
        return self._config.rewire

    def setTau(self, tau: float | None) -> None:
        """APF threshold override (None: the validity checker's τ)."""
        self._set(tau=None if tau is None else float(tau))

    def getTau(self) -> float | None:
        return self._config.tau

    def setMaxNodes(self, n: int) -> None:
        """Node budget per attempt."""
        self._set(max_nodes=int(n))

    def getMaxNodes(self) -> int:
        return self._config.max_nodes

    def setSeed(self, seed: int | None) -> None:
        """Seed of the planner's generator (None: drawn from OMPL's RNG per solve)."""
        self._set(seed=None if seed is None else int(seed))

    def getSeed(self) -> int | None:
        return self._config.seed

    # -- statistics ----------------------------------------------------------
    @property
    def last_result(self) -> CoreResult | None:
        """Everything the last :meth:`solve` computed (None before)."""
        return self._last

    @property
    def nodes_explored(self) -> int:
        """Tree nodes created in the last solve (both trees, all attempts)."""
        return 0 if self._last is None else self._last.nodes_explored

    @property
    def nodes_used(self) -> int:
        """Tree nodes on the last solution before smoothing."""
        return 0 if self._last is None else self._last.nodes_used

    # -- OMPL virtuals -------------------------------------------------------
    def clear(self) -> None:
        super().clear()
        self._last = None

    def setup(self) -> None:
        super().setup()

    @contextmanager
    def _relaxed(self, vc):
        # PlannerInputStates skips start states that si.isValid rejects; the
        # escape rule needs a collision-free start with U >= τ, so the risk
        # gate is lifted while the inputs are read.
        if isinstance(vc, ApfValidityChecker):
            with vc.relaxed():
                yield
        else:
            yield

    def solve(self, ptc: ob.PlannerTerminationCondition) -> ob.PlannerStatus:
        t0 = time.perf_counter()
        si = self.getSpaceInformation()
        vc = si.getStateValidityChecker()
        pis = self.getPlannerInputStates()
        pis.restart()
        with self._relaxed(vc):
            s_state = pis.nextStart()
        if s_state is None:
            self._last = CoreResult(PlanStatus.INVALID_START, "no valid start state")
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_START)
        g_state = pis.nextGoal(ptc)
        if g_state is None:
            self._last = CoreResult(PlanStatus.INVALID_GOAL, "no valid goal state")
            return ob.PlannerStatus(ob.PlannerStatus.INVALID_GOAL)
        space = self._space
        start = space.state_to_array(s_state)
        goal = space.state_to_array(g_state)
        cfg = self._config
        pdef = self.getProblemDefinition()
        if pdef.hasOptimizationObjective():
            obj = pdef.getOptimizationObjective()
            lam = getattr(obj, "risk_weight", None)
            if lam is not None and lam != cfg.risk_weight:
                cfg = dataclasses.replace(cfg, risk_weight=float(lam))
        if isinstance(vc, ApfValidityChecker):
            evaluator = vc.evaluator
            mv = si.getMotionValidator()
            if isinstance(mv, BatchedMotionValidator):
                resolution = mv.resolution
            else:
                resolution = resolution_for(vc.collision_checker.robot, cfg.resolution_fraction)
        else:
            logger.warning(
                "ARRTstar: the validity checker is not an ApfValidityChecker; checking states "
                "one by one through si.isValid (slow, no APF escape)"
            )
            evaluator = _PerStateEvaluator(si, space)
            resolution = _fallback_resolution(space, si)
        seed = cfg.seed
        if seed is None:
            seed = ou.RNG().uniformInt(0, 2**31 - 2)
        core = plan_arrtstar(
            start,
            goal,
            evaluator,
            resolution,
            cfg,
            rng=np.random.default_rng(seed),
            stop=lambda: bool(ptc()),
            low=space.bounds_low,
            high=space.bounds_high,
        )
        self._last = core
        if core.status is PlanStatus.EXACT_SOLUTION:
            states = space.from_array(core.path, si)
            path = og.PathGeometric(si, states)
            pdef.addSolutionPath(path, False, 0.0, self.getName())
        elif core.reason:
            logger.info("ARRTstar: %s (%s)", core.status.name, core.reason)
        ompl_logging.pump()
        logger.debug(
            "ARRTstar: %s in %.1f ms (%d nodes, %d used)",
            core.status.name,
            (time.perf_counter() - t0) * 1e3,
            core.nodes_explored,
            core.nodes_used,
        )
        return ob.PlannerStatus(_OMPL_STATUS[core.status])

    def fill_planner_data(self, data: ob.PlannerData) -> None:
        """Add both trees of the last solve to ``data`` (tag 1 start tree, 2 goal tree).

        Called as ``planner.getPlannerData(data)`` from Python. The states are
        copied into ``data`` (``decoupleFromPlanner``).
        """
        if self._last is None or not self._last.trees:
            return
        si = data.getSpaceInformation()
        keep = []
        for tag, tree in enumerate(self._last.trees, start=1):
            states = self._space.from_array(tree.q, si) if len(tree.q) else []
            keep.extend(states)
            idx = []
            for k, st in enumerate(states):
                v = ob.PlannerDataVertex(st, tag)
                if k == 0:
                    idx.append(data.addStartVertex(v) if tree.is_start else data.addGoalVertex(v))
                else:
                    idx.append(data.addVertex(v))
            for k, p in enumerate(tree.parent):
                if p >= 0:
                    data.addEdge(idx[int(p)], idx[k])
        data.decoupleFromPlanner()
        del keep


def _fallback_resolution(space: JointStateSpace, si: ob.SpaceInformation):
    from hrc_ompl.validity import EdgeResolution

    lvs = space.getLongestValidSegmentLength()
    return EdgeResolution((1.0,) * space.dimension, 1.0, fraction=max(lvs, 1e-3))
