"""Magnetization design.

The psi_tip scan and its optimum, pattern comparison, calibration of M (or Lambda) to a
measured extreme, and the fixation mold.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from amscr_ros.model.accel import resolve_engine
from amscr_ros.model.budget import Budget, check_budget
from amscr_ros.model.continuation import ContinuationOptions
from amscr_ros.model.errors import (
    ModelError,
    ModelInputError,
    validate_finite,
    validate_int,
    validate_scalar,
)
from amscr_ros.model.patterns import PATTERN_SHAPES, Pattern
from amscr_ros.model.robot import Robot
from amscr_ros.model.workspace import (
    DEFAULT_STEP_RAD,
    Workspace,
    WorkspaceBatch,
    workspace,
    workspace_batch,
    workspace_cost,
)

Array = NDArray[np.float64]

PLATEAU_TOLERANCE_RAD = float(np.radians(0.1))
"""The plateau around the optimum: psi_tip where |theta_max-| is within 0.1 deg of it."""


@dataclass(frozen=True)
class TipScan:
    """|theta_max-| (and the rest of the workspace) against psi_tip (rad).

    ``optimal_tip`` maximizes |theta_max-|; ``plateau`` is the [low, high] range of
    psi_tip whose |theta_max-| is within ``PLATEAU_TOLERANCE_RAD`` of the optimum.
    """

    pattern: str
    tips: Array
    workspaces: WorkspaceBatch

    @property
    def abs_max_minus(self) -> Array:
        """(T,) |theta_max-| (rad)."""
        return np.abs(self.workspaces.max_minus)

    @property
    def optimal_index(self) -> int:
        return int(np.nanargmax(self.abs_max_minus))

    @property
    def optimal_tip(self) -> float:
        """psi_tip maximizing |theta_max-| (rad)."""
        return float(self.tips[self.optimal_index])

    @property
    def optimal_max_minus(self) -> float:
        """theta_max- at the optimum (rad, negative)."""
        return float(self.workspaces.max_minus[self.optimal_index])

    @property
    def plateau(self) -> tuple[float, float]:
        """Contiguous psi_tip range around the optimum within the tolerance (rad)."""
        ok = self.abs_max_minus >= self.abs_max_minus[self.optimal_index] - PLATEAU_TOLERANCE_RAD
        k = self.optimal_index
        lo = k
        while lo > 0 and ok[lo - 1]:
            lo -= 1
        hi = k
        while hi < ok.size - 1 and ok[hi + 1]:
            hi += 1
        return float(self.tips[lo]), float(self.tips[hi])


def scan_tip_angle(
    robot: Robot,
    tips_rad: ArrayLike,
    *,
    pattern: str = "linear",
    sides: tuple[int, ...] = (-1,),
    phi_limit_rad: float = 2.0 * np.pi,
    options: ContinuationOptions = ContinuationOptions(),
    engine: str | None = None,
) -> TipScan:
    """Workspaces of ``robot`` with ``pattern`` at every psi_tip in ``tips_rad`` (batched).

    By default only the - side is swept (the design target is |theta_max-|), up to one
    turn; ``sides=(1, -1)`` adds theta_max+ (nan where a side was not swept).
    """
    if pattern not in PATTERN_SHAPES or pattern == "uniform":
        names = ", ".join(p for p in PATTERN_SHAPES if p != "uniform")
        raise ModelInputError(
            f"pattern for a psi_tip scan must be one of {names}, got {pattern!r}"
        )
    tips = validate_finite("psi_tip (rad)", tips_rad).ravel()
    if tips.size == 0:
        raise ModelInputError("psi_tip (rad) needs at least one value")
    name = resolve_engine(engine)
    n = robot.n
    samples = int(np.floor(phi_limit_rad / min(DEFAULT_STEP_RAD, options.max_step))) + 50
    per_robot, seconds = workspace_cost(n, samples, tips.size, len(sides), name)
    check_budget(
        f"a psi_tip scan of {tips.size} workspaces at n = {n}",
        seconds=seconds,
        memory_bytes=per_robot,
        advice="fewer psi_tip values (a larger step) or fewer segments",
    )
    # in pieces whose arrays (psi and the sweeps' states) stay within a quarter of the
    # memory budget, so that any number of psi_tip values runs in bounded memory
    chunk = max(1, int(Budget.from_env().memory_bytes / 4 // (per_robot + 8.0 * n)))
    parts = []
    for k in range(0, tips.size, chunk):
        psi = np.stack([Pattern(pattern, float(t))(robot.s_nodes) for t in tips[k : k + chunk]])
        parts.append(
            workspace_batch(
                psi,
                robot.weights,
                robot.lam,
                options=options,
                sides=sides,
                phi_limit_rad=phi_limit_rad,
                engine=name,
            )
        )
    ws = parts[0] if len(parts) == 1 else WorkspaceBatch(
        *(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(WorkspaceBatch))
    )  # fmt: skip
    return TipScan(pattern, tips, ws)


def compare_patterns(
    robot: Robot,
    tip_rad: float,
    patterns: tuple[str, ...] = ("uniform", "linear", "square", "exponential", "sinusoidal"),
    *,
    engine: str | None = None,
) -> dict[str, Workspace]:
    """Workspace of each pattern at equal psi_tip (rad)."""
    validate_scalar("psi_tip (rad)", tip_rad, low=-10.0, high=10.0)
    return {
        name: workspace(
            robot.with_(pattern=Pattern(name, 0.0 if name == "uniform" else tip_rad)),
            engine=engine,
        )
        for name in patterns
    }


CALIBRATION_WORKSPACES = 40
"""Workspaces a calibration may need: brentq to xtol 1e-10 on the bracket (measured 12-16)."""


@dataclass(frozen=True)
class Calibration:
    """Lambda (and M at the robot's field) that reproduce a target extreme tip angle."""

    lam: float
    magnetization_a_per_m: float
    target_rad: float
    achieved_rad: float
    robot: Robot


def calibrate(
    robot: Robot,
    target_rad: float,
    *,
    lam_bracket: tuple[float, float] = (0.05, 200.0),
    xtol: float = 1e-10,
    engine: str | None = None,
) -> Calibration:
    """Find Lambda so that theta_max+ of ``robot`` equals ``target_rad`` (brentq).

    theta_max+ grows monotonically with Lambda over the bracket for the patterns of
    model.md; the bracket ends must enclose the target, else a clear error.
    """
    target = validate_scalar("target tip angle (rad)", target_rad, low=1e-6, high=np.pi * 1.5)
    per_robot, seconds = workspace_cost(
        robot.n, 361, CALIBRATION_WORKSPACES, 2, resolve_engine(engine)
    )
    check_budget(
        f"a calibration at n = {robot.n} (up to {CALIBRATION_WORKSPACES} workspaces)",
        memory_bytes=per_robot,
        seconds=seconds,
        advice="fewer segments (the calibration converges in n: see docs/benchmarks.md)",
    )

    def extreme(lam: float) -> float:
        r = robot.with_(params=robot.params.with_lambda(lam))
        return workspace(r, engine=engine).max_plus

    from scipy.optimize import brentq

    lo, hi = lam_bracket
    f_lo, f_hi = extreme(lo) - target, extreme(hi) - target
    if f_lo * f_hi > 0:
        raise ModelInputError(
            f"target tip angle {np.degrees(target):.4g} deg is outside the range reached "
            f"for Lambda in [{lo:g}, {hi:g}] "
            f"({np.degrees(f_lo + target):.4g} .. {np.degrees(f_hi + target):.4g} deg)"
        )
    lam = brentq(lambda x: extreme(x) - target, lo, hi, xtol=xtol)
    fitted = robot.with_(params=robot.params.with_lambda(lam))
    return Calibration(lam, fitted.params.magnetization_a_per_m, target, extreme(lam), fitted)


@dataclass(frozen=True)
class Mold:
    """Groove of the fixation mold: the centreline the sample is held on while magnetized.

    Attributes
    ----------
    arc_length_mm : (K,) array
        Position along the sample (mm).
    x_mm, y_mm : (K,) arrays
        Groove centreline (mm), x(l) = int cos psi, y(l) = int sin psi.
    psi_rad : (K,) array
        Magnetization angle along the sample.
    width_mm : float
        Groove width (the sample's in-plane thickness, mm).
    """

    arc_length_mm: Array
    x_mm: Array
    y_mm: Array
    psi_rad: Array
    width_mm: float

    def write_csv(self, path: str | Path) -> Path:
        """Centreline as CSV: l_mm, x_mm, y_mm, psi_deg."""
        path = Path(path)
        data = np.column_stack(
            [self.arc_length_mm, self.x_mm, self.y_mm, np.degrees(self.psi_rad)]
        )
        np.savetxt(
            path, data, delimiter=",", header="l_mm,x_mm,y_mm,psi_deg", comments="", fmt="%.6f"
        )
        return path

    def outline_mm(self) -> Array:
        """(2K + 1, 2) closed outline of the groove (mm): both walls, offset +-width/2."""
        dx, dy = np.gradient(self.x_mm), np.gradient(self.y_mm)
        norm = np.hypot(dx, dy)
        nx, ny = -dy / norm, dx / norm
        half = 0.5 * self.width_mm
        left = np.column_stack([self.x_mm + half * nx, self.y_mm + half * ny])
        right = np.column_stack([self.x_mm - half * nx, self.y_mm - half * ny])
        ring = np.vstack([left, right[::-1], left[:1]])
        return ring

    def write_svg(self, path: str | Path, *, margin_mm: float = 3.0) -> Path:
        """Mold outline as SVG in mm: the block, the groove outline and its centreline."""
        path = Path(path)
        ring = self.outline_mm()
        x0, y0 = ring.min(axis=0) - margin_mm
        x1, y1 = ring.max(axis=0) + margin_mm
        w, h = x1 - x0, y1 - y0

        def pts(arr: Array) -> str:
            # SVG y grows downward: flip so the drawing matches the mold coordinates
            return " ".join(f"{x - x0:.4f},{y1 - y:.4f}" for x, y in arr)

        centre = np.column_stack([self.x_mm, self.y_mm])
        svg = (
            f'<svg xmlns="http://www.w3.org/2000/svg" width="{w:.4f}mm" height="{h:.4f}mm" '
            f'viewBox="0 0 {w:.4f} {h:.4f}">\n'
            "  <title>amscr_ros fixation mold groove "
            f"({self.arc_length_mm[-1]:.3g} mm sample)</title>\n"
            f'  <rect id="block" x="0" y="0" width="{w:.4f}" height="{h:.4f}" '
            'fill="none" stroke="black" stroke-width="0.1"/>\n'
            f'  <polygon id="groove" points="{pts(ring)}" '
            'fill="none" stroke="red" stroke-width="0.05"/>\n'
            f'  <polyline id="centreline" points="{pts(centre)}" '
            'fill="none" stroke="blue" stroke-width="0.03" stroke-dasharray="0.3,0.2"/>\n'
            "</svg>\n"
        )
        path.write_text(svg)
        return path


MAX_MOLD_POINTS = 1_000_000
"""Centreline samples at most (a 30 mm groove at 30 nm; the CSV is then 40 MB)."""


def mold(
    robot: Robot,
    *,
    points: int = 601,
    span: str = "free",
) -> Mold:
    """Fixation mold groove for the robot's pattern.

    Parameters
    ----------
    robot : Robot
        Its pattern and sample geometry (free and clamped length, thickness).
    points : int
        Centreline samples.
    span : {"free", "sample"}
        ``free`` (default): psi(s) spans the free length as in the model, s = (l - clamped)/L,
        and the clamped part keeps psi(0) (it does not bend, so its magnetization does
        not matter; a straight lead-in keeps it simple to clamp). ``sample``: psi(s)
        spans the whole sample, s = l / (L + clamped): for the linear pattern the groove
        is then one circular arc.
    """
    if span not in ("free", "sample"):
        raise ModelInputError(f"mold span must be 'free' or 'sample', got {span!r}")
    points = validate_int("mold points", points, low=2, high=MAX_MOLD_POINTS)
    p = robot.params
    total_mm = (p.free_length_m + p.clamped_length_m) * 1e3
    clamp_mm = p.clamped_length_m * 1e3
    length = np.linspace(0.0, total_mm, int(points))
    if span == "free":
        s = np.clip((length - clamp_mm) / (p.free_length_m * 1e3), 0.0, 1.0)
    else:
        s = length / total_mm
    from scipy.integrate import cumulative_trapezoid

    psi = robot.pattern(s)
    x = cumulative_trapezoid(np.cos(psi), length, initial=0.0)
    y = cumulative_trapezoid(np.sin(psi), length, initial=0.0)
    if not np.all(np.isfinite(x)):
        raise ModelError("mold centreline is not finite")  # pragma: no cover
    return Mold(length, x, y, psi, p.thickness_m * 1e3)
