"""Resource budgets: what a computation will need, estimated before it starts.

Every computation whose cost grows with its input (segments n, grid sizes, waypoints,
psi_tip values) estimates its memory and its running time first and is refused with one
line when either is above the budget, instead of dying of a MemoryError or running for
hours:

memory
    the largest arrays it holds at once (bytes). Default 2 GiB;
    ``$AMSCR_MEMORY_BUDGET_MB`` changes it.
time
    the estimated running time (s): its work (segments x solver steps, or map points x
    segments) times the cost of one unit with the engine that runs it (:data:`COSTS`,
    measured on the 2-core benchmark machine, docs/engine.md; an estimate, right to a
    factor of a few on other machines). Default 5 minutes; ``$AMSCR_TIME_BUDGET_S``
    changes it.

Computations that can run in pieces (psi_tip scans, long field updates) do so in bounded
memory instead, and only their time is budgeted.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

from amscr_ros.model.errors import ModelInputError

DEFAULT_MEMORY_BYTES = 2 * 2**30
DEFAULT_SECONDS = 300.0
MEMORY_ENV = "AMSCR_MEMORY_BUDGET_MB"
TIME_ENV = "AMSCR_TIME_BUDGET_S"

COSTS: dict[tuple[str, str], tuple[float, float]] = {
    ("map", "c"): (0.0, 2e-8),
    ("map", "numpy"): (0.0, 1.2e-6),
    ("step", "c"): (3e-7, 1e-7),
    ("step", "numpy"): (1e-5, 4e-7),
}
"""Seconds per unit of work, by (kind, engine): (per step, per step and segment). ``map``:
a map point times its free segments (about two Newton iterations); ``step``: one solver
step (a Newton iteration) of a branch, times the rod's segments. Measured with
``amscr bench`` (n = 10 .. 10000) and rounded up."""


@dataclass(frozen=True)
class Budget:
    """Limits of one computation: memory (bytes) and estimated running time (s)."""

    memory_bytes: float = DEFAULT_MEMORY_BYTES
    seconds: float = DEFAULT_SECONDS

    @classmethod
    def from_env(cls) -> Budget:
        """The defaults, or ``$AMSCR_MEMORY_BUDGET_MB`` and ``$AMSCR_TIME_BUDGET_S`` if set."""
        return cls(
            memory_bytes=_env_number(MEMORY_ENV, DEFAULT_MEMORY_BYTES / 2**20) * 2**20,
            seconds=_env_number(TIME_ENV, DEFAULT_SECONDS),
        )


def estimate_seconds(kind: str, engine: str, steps: float, n: int) -> float:
    """Estimated running time (s) of ``steps`` units of ``kind`` on a rod of n segments."""
    per_step, per_segment = COSTS[(kind, engine)]
    return steps * (per_step + per_segment * n)


def _env_number(name: str, default: float) -> float:
    raw = os.environ.get(name, "").strip()
    if not raw:
        return default
    try:
        value = float(raw)
    except ValueError as err:
        raise ModelInputError(f"${name} must be a positive number, got {raw!r}") from err
    if not (math.isfinite(value) and value > 0):
        raise ModelInputError(f"${name} must be a positive number, got {raw!r}")
    return value


def _bytes_text(x: float) -> str:
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if x >= size:
            return f"{x / size:.3g} {unit}"
    return f"{x:.0f} B"


def _seconds_text(x: float) -> str:
    if x >= 7200:
        return f"{x / 3600:.3g} h"
    if x >= 120:
        return f"{x / 60:.3g} min"
    return f"{x:.3g} s"


def check_budget(
    what: str,
    *,
    memory_bytes: float = 0.0,
    seconds: float = 0.0,
    advice: str,
    budget: Budget | None = None,
) -> None:
    """Refuse ``what`` (one line) when its estimated memory or time exceeds the budget.

    Parameters
    ----------
    what : str
        The computation and its size, as the message should say it
        (``"an energy map of 1441 x 1441 points at n = 100000"``).
    memory_bytes : float
        Estimated peak of its arrays (bytes).
    seconds : float
        Estimated running time (s), e.g. from :func:`estimate_seconds`.
    advice : str
        What to make smaller (``"a coarser grid or fewer segments"``).
    budget : Budget, optional
        Default: :meth:`Budget.from_env`.
    """
    b = Budget.from_env() if budget is None else budget
    if memory_bytes > b.memory_bytes:
        raise ModelInputError(
            f"{what} needs about {_bytes_text(memory_bytes)} of memory, above the budget of "
            f"{_bytes_text(b.memory_bytes)} (${MEMORY_ENV}); use {advice}"
        )
    if seconds > b.seconds:
        raise ModelInputError(
            f"{what} would take about {_seconds_text(seconds)} (an estimate), above the "
            f"budget of {_seconds_text(b.seconds)} (${TIME_ENV}); use {advice}"
        )
