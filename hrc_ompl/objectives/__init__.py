"""Optimization objectives: path length + λ_H × APF risk along the motion.

>>> from hrc_ompl.objectives import ApfPathObjective
>>> ss.setOptimizationObjective(ApfPathObjective(si, validity_checker))   # doctest: +SKIP
"""

from hrc_ompl.objectives.apf import DEFAULT_RISK_WEIGHT, ApfPathObjective, motion_costs, path_cost

__all__ = ["DEFAULT_RISK_WEIGHT", "ApfPathObjective", "motion_costs", "path_cost"]
