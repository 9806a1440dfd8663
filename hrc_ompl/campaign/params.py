"""Randomised scenario parameters: a number, or a distribution drawn once per trial seed.

A scenario field that says ``speed_mps = 1.2`` is fixed; one that says
``speed_mps = { uniform = [0.8, 1.6] }`` is drawn per seed; ``{ choice = [...] }``
picks one of the listed values (numbers, vectors, booleans or strings).
Vectors may mix fixed and random elements: ``start_m = [{ uniform = [1.0, 1.4] }, -2.5]``.

:func:`parse_param` turns the file form (dicts, lists) into :class:`Uniform` /
:class:`Choice` objects, :func:`draw` resolves a parameter with a
``numpy.random.Generator``, and :func:`param_to_data` goes back to the file form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hrc_ompl.errors import InputError

__all__ = ["Choice", "Uniform", "draw", "param_to_data", "parse_param"]


@dataclass(frozen=True)
class Uniform:
    """A value drawn uniformly from ``[low, high]`` (``low <= high``, both finite)."""

    low: float
    high: float

    def __post_init__(self) -> None:
        lo, hi = float(self.low), float(self.high)
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
            raise InputError(f"uniform range must be finite with low <= high, got [{lo}, {hi}]")
        object.__setattr__(self, "low", lo)
        object.__setattr__(self, "high", hi)


@dataclass(frozen=True)
class Choice:
    """One of ``values`` (at least one), each equally likely."""

    values: tuple

    def __post_init__(self) -> None:
        vals = tuple(_freeze(v) for v in self.values)
        if not vals:
            raise InputError("choice needs at least one value, got none")
        object.__setattr__(self, "values", vals)


def _freeze(v: Any) -> Any:
    if isinstance(v, list | tuple):
        return tuple(_freeze(x) for x in v)
    return v


def parse_param(value: Any, name: str) -> Any:
    """The file form of a parameter -> a number, tuple, :class:`Uniform` or :class:`Choice`.

    Raises :class:`InputError` naming ``name`` for an unknown or malformed
    distribution table.
    """
    if isinstance(value, Uniform | Choice):
        return value
    if isinstance(value, dict):
        keys = set(value)
        if keys == {"uniform"}:
            r = value["uniform"]
            if not isinstance(r, list | tuple) or len(r) != 2:
                raise InputError(f"{name}: uniform must be [low, high], got {r!r}")
            try:
                return Uniform(float(r[0]), float(r[1]))
            except (TypeError, ValueError) as exc:
                raise InputError(f"{name}: {exc}") from exc
        if keys == {"choice"}:
            vals = value["choice"]
            if not isinstance(vals, list | tuple):
                raise InputError(f"{name}: choice must be a list of values, got {vals!r}")
            try:
                return Choice(tuple(vals))
            except InputError as exc:
                raise InputError(f"{name}: {exc}") from exc
        raise InputError(
            f"{name}: a distribution table must be {{uniform = [low, high]}} or "
            f"{{choice = [...]}}, got keys {sorted(keys)}"
        )
    if isinstance(value, list | tuple):
        return tuple(parse_param(v, f"{name}[{i}]") for i, v in enumerate(value))
    return value


def draw(value: Any, rng: np.random.Generator) -> Any:
    """Resolve ``value`` with ``rng``: distributions are drawn, tuples element by element.

    Draws happen in a fixed order (depth first), so a seed fixes every value.
    """
    if isinstance(value, Uniform):
        return float(rng.uniform(value.low, value.high)) if value.high > value.low else value.low
    if isinstance(value, Choice):
        return draw(value.values[int(rng.integers(len(value.values)))], rng)
    if isinstance(value, tuple):
        return tuple(draw(v, rng) for v in value)
    return value


def is_random(value: Any) -> bool:
    """True if ``value`` contains a distribution."""
    if isinstance(value, Uniform | Choice):
        return True
    if isinstance(value, tuple):
        return any(is_random(v) for v in value)
    return False


def param_to_data(value: Any) -> Any:
    """The file form of a parameter (inverse of :func:`parse_param`)."""
    if isinstance(value, Uniform):
        return {"uniform": [value.low, value.high]}
    if isinstance(value, Choice):
        return {"choice": [param_to_data(v) for v in value.values]}
    if isinstance(value, tuple):
        return [param_to_data(v) for v in value]
    return value


def check_number(value: Any, name: str, *, low: float | None = None, positive: bool = False):
    """Validate a (possibly random) scalar parameter: finite numbers within bounds."""
    vals: list[Any]
    if isinstance(value, Uniform):
        vals = [value.low, value.high]
    elif isinstance(value, Choice):
        vals = list(value.values)
    else:
        vals = [value]
    for v in vals:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{name} must be a finite number, got {v!r}")
        if positive and v <= 0:
            raise InputError(f"{name} must be > 0, got {v!r}")
        if low is not None and v < low:
            raise InputError(f"{name} must be >= {low}, got {v!r}")
    return value


def check_vector(value: Any, name: str, n: int) -> tuple:
    """Validate a (possibly random) vector parameter of ``n`` finite numbers."""
    if isinstance(value, Choice):
        for v in value.values:
            check_vector(v, name, n)
        return value
    if not isinstance(value, tuple) or len(value) != n:
        raise InputError(f"{name} must be a list of {n} numbers, got {param_to_data(value)!r}")
    for i, v in enumerate(value):
        check_number(v, f"{name}[{i}]")
    return value
