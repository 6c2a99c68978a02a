"""Precomputed branch tables and the predictor that follows them.

The energy depends on the field direction only through phi - psi - theta, so it is
2 pi-periodic in phi: every stable branch is a translate P(phi - 2 pi k) of the
*principal branch* P, the one reached from the straight robot by ramping the field up
at phi = 0 and sweeping both ways until it ends at its folds phi- < 0 < phi+.
:class:`BranchTable` stores P on a fine grid with its exact tangent dP/dphi (cubic
Hermite interpolation, error ~ h^4), cached on disk per robot and field magnitude.

:class:`BranchPredictor` answers "what posture for this field, given the history?":
while the field stays at the table's magnitude and the robot on a translate of P away
from the folds, a table lookup; otherwise (ramps, other magnitudes, the last stretch
before a fold and the snap itself) the live continuation of
:class:`~amscr_ros.model.response.BranchFollower`, re-attaching to the table as soon as
its state is found there again. Both give the same postures (tested).
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from amscr_ros.model import energy as E
from amscr_ros.model.accel import resolve_engine
from amscr_ros.model.budget import check_budget, estimate_seconds
from amscr_ros.model.continuation import ContinuationOptions, follow
from amscr_ros.model.errors import validate_scalar
from amscr_ros.model.linalg import factor_and_solve
from amscr_ros.model.response import BranchFollower, Snap, _field_lambda, ramp_up
from amscr_ros.model.robot import Robot

Array = NDArray[np.float64]

TABLE_VERSION = 1
DEFAULT_TABLE_STEP_RAD = float(np.radians(0.1))
FOLD_MARGIN_RAD = float(np.radians(2.0))
"""Table lookups stay this far from the folds; closer, the live continuation takes over."""
ATTACH_TOL_RAD = 1e-7
MAGNITUDE_MATCH_REL = 1e-9


CACHE_ENV = "AMSCR_CACHE_DIR"
"""Environment variable that chooses the cache folder (the tests set it per session)."""


def cache_dir() -> Path:
    """Where tables are cached: the user's cache folder, never the source or install tree.

    ``$AMSCR_CACHE_DIR`` if set; else ``$XDG_CACHE_HOME/amscr_ros``; else
    ``~/.cache/amscr_ros`` (the XDG base-directory default).
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "amscr_ros"


@dataclass(frozen=True)
class BranchTable:
    """The principal branch of one robot at one field magnitude.

    Attributes
    ----------
    phi_rad : (K,) array
        Grid of field directions over the branch's existence interval.
    theta : (K, n) array
        Postures on the grid (rad).
    slope : (K, n) array
        d theta / d phi on the grid.
    fold_minus_rad, fold_plus_rad : float
        Where the branch ends (nan when it does not end within +-720 deg; then it is
        periodic and stored over one turn).
    lam : float
        Lambda of the table.
    key : str
        Hash of everything the table depends on.
    """

    phi_rad: Array
    theta: Array
    slope: Array
    fold_minus_rad: float
    fold_plus_rad: float
    lam: float
    key: str

    @property
    def periodic(self) -> bool:
        return not np.isfinite(self.fold_plus_rad)

    def window(self) -> tuple[float, float]:
        """Range of phi (principal coordinates) where lookups are trusted."""
        if self.periodic:
            return -np.pi, np.pi
        return self.fold_minus_rad + FOLD_MARGIN_RAD, self.fold_plus_rad - FOLD_MARGIN_RAD

    def reduce(self, phi: float, turns: int) -> float:
        """Principal coordinate of ``phi`` on the translate ``turns``."""
        x = phi - 2.0 * np.pi * turns
        if self.periodic:
            x = (x + np.pi) % (2.0 * np.pi) - np.pi
        return x

    def lookup(self, x: float) -> Array:
        """Posture (n,) at principal coordinate ``x`` (cubic Hermite interpolation)."""
        grid = self.phi_rad
        j = int(np.clip(np.searchsorted(grid, x) - 1, 0, grid.size - 2))
        h = grid[j + 1] - grid[j]
        u = (x - grid[j]) / h
        h00 = (1 + 2 * u) * (1 - u) ** 2
        h10 = u * (1 - u) ** 2
        h01 = u * u * (3 - 2 * u)
        h11 = u * u * (u - 1)
        return (
            h00 * self.theta[j]
            + h10 * h * self.slope[j]
            + h01 * self.theta[j + 1]
            + h11 * h * self.slope[j + 1]
        )

    def save(self, path: Path) -> Path:
        """Write the table to ``path`` atomically.

        The data go to a temporary file with a unique name in the same folder, are flushed
        to disk and then renamed over ``path``: a reader sees the old file or the complete
        new one, never a partial one, and two builders writing at once each rename a
        complete file (the last one wins; both hold the same table).
        """
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
        tmp = Path(tmp_name)
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez_compressed(
                    f,
                    phi_rad=self.phi_rad,
                    theta=self.theta,
                    slope=self.slope,
                    folds=np.array([self.fold_minus_rad, self.fold_plus_rad]),
                    lam=self.lam,
                    key=np.array(self.key),
                    version=TABLE_VERSION,
                )
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: Path, key: str) -> BranchTable | None:
        """The table at ``path`` if it is readable, complete and was built for ``key``; else None.

        Any failure to read it (missing, truncated, not an NPZ, wrong shapes, another
        version or key) gives None, so that the caller rebuilds it.
        """
        try:
            return cls._read(path, key)
        except Exception:  # noqa: BLE001 - a damaged cache is rebuilt, whatever the damage
            return None

    @classmethod
    def _read(cls, path: Path, key: str) -> BranchTable | None:
        with np.load(path, allow_pickle=False) as d:
            if int(d["version"]) != TABLE_VERSION or str(d["key"]) != key:
                return None
            phi = np.asarray(d["phi_rad"], dtype=np.float64)
            theta = np.asarray(d["theta"], dtype=np.float64)
            slope = np.asarray(d["slope"], dtype=np.float64)
            folds = np.asarray(d["folds"], dtype=np.float64)
            lam = float(d["lam"])
        if (
            phi.ndim != 1
            or phi.size < 2
            or theta.ndim != 2
            or theta.shape[0] != phi.size
            or slope.shape != theta.shape
            or folds.shape != (2,)
            or not (np.all(np.isfinite(phi)) and np.all(np.diff(phi) > 0.0))
            or not (np.all(np.isfinite(theta)) and np.all(np.isfinite(slope)))
        ):
            return None
        return cls(phi, theta, slope, float(folds[0]), float(folds[1]), lam, key)


def table_key(robot: Robot, lam: float, step_rad: float) -> str:
    """Hash of what a table depends on: psi, weights, Lambda, grid step."""
    h = hashlib.sha256()
    for arr in (
        robot.psi,
        robot.weights,
        np.array([lam, step_rad, TABLE_VERSION], dtype=np.float64),
    ):
        h.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
    return h.hexdigest()[:24]


def build_table(
    robot: Robot,
    magnitude_a_per_m: float | None = None,
    *,
    step_rad: float = DEFAULT_TABLE_STEP_RAD,
    options: ContinuationOptions = ContinuationOptions(),
) -> BranchTable:
    """Compute the principal branch table (see module docstring)."""
    lam = float(_field_lambda(robot, magnitude_a_per_m))
    psi, w = robot.psi, robot.weights
    limit = 4.0 * np.pi
    samples = 2.0 * (limit / validate_scalar("table step (rad)", step_rad, low=1e-6, high=1.0))
    check_budget(
        f"a branch table of {samples:.3g} postures at n = {robot.n}",
        memory_bytes=8.0 * robot.n * samples * 4,  # postures, slopes, and their halves
        seconds=estimate_seconds("step", resolve_engine(None), 3.0 * samples, robot.n),
        advice="a larger table step or fewer segments",
    )
    start = ramp_up(robot, 0.0, lam, options=options).theta[-1]
    grid = np.arange(0.0, limit + 0.5 * step_rad, step_rad)
    sides = []
    folds = []
    for sign in (1.0, -1.0):
        res = follow(
            start, psi, w, sign * grid, np.full(grid.size, lam), stop_at_fold=True, options=options
        )
        sides.append((sign * grid[: res.reached], res.theta[: res.reached]))
        fold = [ev.phi for ev in res.events if ev.kind == "fold"]
        folds.append(fold[0] if fold else float("nan"))
    (pp, tp), (pm, tm) = sides
    phi = np.concatenate([pm[::-1], pp[1:]])
    theta = np.vstack([tm[::-1], tp[1:]])
    fold_plus, fold_minus = folds
    if not (np.isfinite(fold_plus) and np.isfinite(fold_minus)):
        fold_plus = fold_minus = float("nan")
    alpha = phi[:, None] - psi
    mu = lam * w / robot.n**2
    c = alpha - theta
    hd = E.stiffness_diagonal(robot.n) + mu * np.cos(c)
    slope, _ = factor_and_solve(hd, mu * np.cos(c))
    return BranchTable(
        phi,
        theta,
        slope,
        float(fold_minus),
        float(fold_plus),
        lam,
        table_key(robot, lam, step_rad),
    )


@dataclass(frozen=True)
class CachedTable:
    """A branch table and where it came from (:func:`cached_table`).

    Attributes
    ----------
    table : BranchTable
    path : Path
        The cache file of this table.
    source : {"loaded", "built", "rebuilt"}
        Read from the cache; computed because there was no cache file; computed because
        the cache file could not be used (damaged, another version).
    saved : bool
        Whether the computed table was written to ``path`` (always True when loaded).
    note : str
        Why it was not saved (the OS error), or "".
    """

    table: BranchTable
    path: Path
    source: str
    saved: bool
    note: str = ""

    def describe(self) -> str:
        """One phrase: "loaded from the cache P", "computed and cached as P", ..."""
        if self.source == "loaded":
            return f"loaded from the cache {self.path}"
        what = "computed" if self.source == "built" else "recomputed (cache unreadable)"
        if self.saved:
            return f"{what} and cached as {self.path}"
        return f"{what} (not cached: {self.note})"


def table_path(
    robot: Robot,
    magnitude_a_per_m: float | None = None,
    *,
    step_rad: float = DEFAULT_TABLE_STEP_RAD,
    directory: Path | None = None,
) -> Path:
    """The cache file of the table of ``robot`` at ``magnitude`` (A/m; default: working field)."""
    lam = float(_field_lambda(robot, magnitude_a_per_m))
    key = table_key(robot, lam, step_rad)
    return (directory or cache_dir()) / "branch_tables" / f"{key}.npz"


def cached_table(
    robot: Robot,
    magnitude_a_per_m: float | None = None,
    *,
    step_rad: float = DEFAULT_TABLE_STEP_RAD,
    directory: Path | None = None,
) -> CachedTable:
    """The table of ``robot`` at ``magnitude``: from the cache, or built and cached.

    A cache file that cannot be read for any reason is rebuilt and replaced; a cache
    folder that cannot be written leaves the table in memory only (``saved`` False).
    """
    lam = float(_field_lambda(robot, magnitude_a_per_m))
    key = table_key(robot, lam, step_rad)
    path = table_path(robot, magnitude_a_per_m, step_rad=step_rad, directory=directory)
    existed = path.exists()
    table = BranchTable.load(path, key) if existed else None
    if table is not None:
        return CachedTable(table, path, "loaded", True)
    table = build_table(robot, magnitude_a_per_m, step_rad=step_rad)
    source = "rebuilt" if existed else "built"
    try:
        table.save(path)
    except OSError as err:
        return CachedTable(table, path, source, False, f"{err.strerror or err}: {path.parent}")
    return CachedTable(table, path, source, True)


def load_or_build_table(
    robot: Robot,
    magnitude_a_per_m: float | None = None,
    *,
    step_rad: float = DEFAULT_TABLE_STEP_RAD,
    directory: Path | None = None,
) -> BranchTable:
    """The cached table of ``robot`` at ``magnitude`` (built and cached on first use)."""
    return cached_table(robot, magnitude_a_per_m, step_rad=step_rad, directory=directory).table


@dataclass(frozen=True)
class Prediction:
    """One predicted posture (angles in rad)."""

    theta: Array
    tip_rad: float
    branch: int
    stable: bool
    margin: float
    snaps: tuple[Snap, ...]
    source: str  # "table" or "continuation"

    @property
    def snapped(self) -> bool:
        return bool(self.snaps)


class BranchPredictor:
    """Follows the field history on the branch table, with live continuation around it."""

    def __init__(
        self,
        robot: Robot,
        *,
        table: BranchTable | None = None,
        table_magnitude_a_per_m: float | None = None,
        options: ContinuationOptions = ContinuationOptions(),
    ) -> None:
        self.robot = robot
        self.follower = BranchFollower(robot, options=options)
        self.table = table
        self._table_lam = table.lam if table is not None else None
        self._turns: int | None = None
        self._x: float | None = None

    def reset(self) -> None:
        self.follower.reset()
        self._turns = None
        self._x = None

    def _attach(self) -> None:
        """Find the translate of the table that holds the follower's state, if any."""
        tbl = self.table
        self._turns = None
        if tbl is None or self.follower.lam != self._table_lam:
            return
        lo, hi = tbl.window()
        phi = self.follower.phi_rad
        base = int(np.floor(phi / (2.0 * np.pi)))
        for k in (base - 1, base, base + 1, base + 2):
            x = tbl.reduce(phi, k)
            if (
                lo <= x <= hi
                and np.max(np.abs(tbl.lookup(x) - self.follower.theta)) <= ATTACH_TOL_RAD
            ):
                self._turns, self._x = k, x
                return

    def update(self, phi_rad: float, magnitude_a_per_m: float) -> Prediction:
        """Predicted posture after moving the field to (phi, |H|).

        A magnitude within ``MAGNITUDE_MATCH_REL`` of the table's counts as the table's
        (a measured field settles on its request exponentially, never exactly); the
        posture error this admits is of that relative order, far below the solver's.
        """
        lam = float(_field_lambda(self.robot, magnitude_a_per_m))
        if (
            self._table_lam is not None
            and abs(lam - self._table_lam) <= MAGNITUDE_MATCH_REL * self._table_lam
        ):
            lam = self._table_lam
            per_field = self.robot.params.lam_per_field
            # M = 0 (a rod with no magnetization): Lambda is 0 at every field
            magnitude_a_per_m = lam / per_field if per_field > 0 else float(magnitude_a_per_m)
        tbl = self.table
        if (
            tbl is not None
            and self._turns is not None
            and self._x is not None  # set together with _turns
            and lam == self._table_lam == self.follower.lam
        ):
            lo, hi = tbl.window()
            x = tbl.reduce(float(phi_rad), self._turns)
            # on the table only if the whole move stays inside the window (no fold crossed)
            if lo <= x <= hi and (
                tbl.periodic
                or abs((float(phi_rad) - self.follower.phi_rad) - (x - self._x)) < 1e-12
            ):
                theta = tbl.lookup(x)
                f = self.follower
                f.theta, f.phi_rad, f._margin = theta, float(phi_rad), None
                self._x = x
                return Prediction(
                    theta, float(theta[-1]), f.branch, True, float("nan"), (), "table"
                )
        snaps = self.follower.update(float(phi_rad), float(magnitude_a_per_m))
        if (
            self._table_lam is not None
            and abs(self.follower.lam - self._table_lam) <= MAGNITUDE_MATCH_REL * self._table_lam
        ):
            self.follower.lam = self._table_lam
        self._attach()
        f = self.follower
        return Prediction(
            f.theta.copy(), f.tip_rad, f.branch, True, float("nan"), snaps, "continuation"
        )

    def margin(self) -> float:
        """Smallest Hessian eigenvalue of the current posture (computed on demand)."""
        return self.follower.margin
