"""The compiled kernels against the numpy path they replace, and the fallback without them.

Every function with ``engine=`` must give the numpy path's numbers with the compiled
kernels (amscr_ros/model/accel.py); without the extension (or with a stale one) the
default engine is numpy and nothing else changes.
"""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from amscr_ros.model import ModelInputError, Pattern, Robot, accel, energy_map, grid_deg
from amscr_ros.model.maps import periodic_columns

needs_c = pytest.mark.skipif(accel.compiled() is None, reason="compiled kernels not built")


def test_the_compiled_kernels_are_built_in_this_checkout() -> None:
    """`make setup` builds them; set AMSCR_ALLOW_NUMPY_ONLY=1 where there is no compiler."""
    if os.environ.get("AMSCR_ALLOW_NUMPY_ONLY"):
        pytest.skip("AMSCR_ALLOW_NUMPY_ONLY is set")
    info = accel.engine_info()
    assert info["compiled"], info["status"]
    assert info["default"] == "c"


@needs_c
def test_small_angle_sin_cos_are_within_an_ulp(tol) -> None:
    ck = accel.compiled()
    for x in np.concatenate([np.linspace(-np.pi / 4, np.pi / 4, 2001), [1e-300, -3e-9, 1e-5]]):
        s, c = ck.small_sincos(float(x))
        assert abs(s - math.sin(x)) <= tol.small_sincos_ulp * math.ulp(math.sin(x))
        assert abs(c - math.cos(x)) <= tol.small_sincos_ulp * math.ulp(math.cos(x))


MAP_CASES = [
    pytest.param(Robot(), 5.0, 5.0, id="default"),
    pytest.param(Robot.from_lambda(30.0), 6.0, 4.0, id="above-convexity"),
    pytest.param(Robot.from_lambda(12.0, pattern=Pattern("linear", 1.5)), 7.0, 3.0, id="linear"),
    pytest.param(Robot.from_lambda(80.0, n=17, discretization="trapezoid"), 9.0, 6.0, id="n17"),
    pytest.param(Robot(n=2), 5.0, 5.0, id="n2"),
    pytest.param(
        Robot.from_lambda(4.0, n=120, pattern=Pattern("square", 1.0)), 20.0, 10.0, id="n120"
    ),
    pytest.param(Robot(n=1), 10.0, 10.0, id="n1"),
]


@needs_c
@pytest.mark.parametrize(("robot_", "phi_step", "tip_step"), MAP_CASES)
def test_map_kernel_equals_the_numpy_path(robot_: Robot, phi_step, tip_step, tol) -> None:
    phis = grid_deg(-400.0, 380.0, phi_step, "phi")
    tips = grid_deg(-370.0, 350.0, tip_step, "tip")
    ref = energy_map(robot_, phis, tips, engine="numpy")
    fast = energy_map(robot_, phis, tips, engine="c")
    for part in ("total", "elastic", "magnetic"):
        np.testing.assert_allclose(
            getattr(fast, part), getattr(ref, part), rtol=0, atol=tol.engines_energy
        )
    np.testing.assert_array_equal(fast.inner_stable, ref.inner_stable)


@needs_c
def test_map_kernel_with_random_patterns_equals_the_numpy_path(tol) -> None:
    rng = np.random.default_rng(7)
    grid = grid_deg(-360.0, 360.0, 8.0, "grid")
    for _ in range(4):
        robot_ = Robot.from_lambda(
            float(rng.choice([3.0, 15.0, 40.0])),
            n=int(rng.integers(3, 14)),
            pattern=Pattern.custom(rng.normal(0.0, 1.5, 4)),
            discretization=str(rng.choice(["paper", "trapezoid"])),
        )
        ref = energy_map(robot_, grid, grid, engine="numpy")
        fast = energy_map(robot_, grid, grid, engine="c")
        np.testing.assert_allclose(fast.total, ref.total, rtol=0, atol=tol.engines_energy)
        np.testing.assert_array_equal(fast.inner_stable, ref.inner_stable)


@needs_c
def test_map_progress_counts_every_row() -> None:
    seen: list[int] = []
    grid = grid_deg(-360.0, 360.0, 3.0, "grid")
    energy_map(Robot(), grid, grid, progress=seen.append, engine="c")
    assert seen[-1] == grid.size and seen == sorted(seen)


def test_periodic_columns_group_whole_turns() -> None:
    phis = np.radians(np.array([-360.0, -180.0, 0.0, 90.0, 180.0, 360.0, 719.9999999999]))
    reps, group = periodic_columns(phis)
    assert reps.size == 4
    assert group[0] == group[2] == group[5]
    assert group[1] == group[4]
    assert len({group[3], group[6], group[0], group[1]}) == 4
    np.testing.assert_array_equal(group[reps], np.arange(reps.size))


def test_without_the_extension_the_default_is_numpy(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(accel, "_CK", None)
    monkeypatch.setattr(accel, "_STATUS", "the compiled kernels are not built (test)")
    monkeypatch.delenv(accel.ENGINE_ENV, raising=False)
    assert accel.resolve_engine(None) == "numpy"
    with pytest.raises(ModelInputError, match="engine 'c' is not available: .*not built"):
        accel.resolve_engine("c")
    info = accel.engine_info()
    assert not info["compiled"] and info["default"] == "numpy"
    grid = grid_deg(-360.0, 360.0, 30.0, "grid")
    assert energy_map(Robot(), grid, grid).total.shape == (grid.size, grid.size)


def test_a_stale_extension_is_not_used() -> None:
    class Old:
        @staticmethod
        def info() -> dict[str, int]:
            return {"api": accel.KERNEL_API - 1}

    module, why = accel.check_module(Old())
    assert module is None and "stale" in why and "make setup" in why

    class Partial:  # the right number, but built from an older source
        @staticmethod
        def info() -> dict[str, int]:
            return {"api": accel.KERNEL_API}

    module, why = accel.check_module(Partial())
    assert module is None and "stale" in why
    module, why = accel.check_module(object())
    assert module is None and "do not answer" in why


def test_engine_names_are_checked(monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(ModelInputError, match="unknown engine 'fortran'; known: c, numpy"):
        accel.resolve_engine("fortran")
    monkeypatch.setenv(accel.ENGINE_ENV, "numpy")
    assert accel.resolve_engine(None) == "numpy"
    monkeypatch.setenv(accel.ENGINE_ENV, "gpu")
    with pytest.raises(ModelInputError, match=r"engine \(\$AMSCR_ENGINE\)"):
        accel.resolve_engine(None)


@pytest.mark.parametrize("bad", ["-1", "two"])
def test_thread_count_is_checked(monkeypatch: pytest.MonkeyPatch, bad: str) -> None:
    monkeypatch.setenv("AMSCR_THREADS", bad)
    with pytest.raises(ModelInputError, match="AMSCR_THREADS"):
        accel.default_threads()


@needs_c
def test_map_kernel_refuses_wrong_arrays() -> None:
    ck = accel.compiled()
    z = np.zeros((2, 3))
    with pytest.raises(TypeError, match="mu"):
        ck.map_rows(z, z, z, z, np.zeros(3, np.float32), np.zeros(1), np.zeros(1, np.int64),
                    z, z, z, np.zeros((2, 3), bool), np.zeros(3, np.int64), np.zeros(2, np.int64),
                    np.zeros(2, np.int64), 1e-10, 0.5, 6, 64, 1)  # fmt: skip


# --- branch following: follow / respond / BranchFollower -------------------------------

REFERENCE_SWEEP_DEG = [0, 360, -360, 0]


def _same_events(a, b, tol) -> None:  # type: ignore[no-untyped-def]
    """Both engines' events agree.

    Snaps start at the exact fold: equal to the solver tolerance. A pitchfork is only
    bracketed (to min_step): equal to that precision, and its new branch to its root.
    """
    assert [e.kind for e in a] == [e.kind for e in b]
    for x, y in zip(a, b, strict=True):
        assert x.segment == y.segment
        if x.kind == "snap":
            assert x.phi_rad == pytest.approx(y.phi_rad, abs=tol.engines_fold_phi)
            assert x.lam == pytest.approx(y.lam, rel=tol.engines_fold_phi)
            assert x.tip_before_rad == pytest.approx(y.tip_before_rad, abs=tol.engines_state)
            assert x.tip_after_rad == pytest.approx(y.tip_after_rad, abs=tol.engines_state)
        else:
            assert x.lam == pytest.approx(y.lam, rel=tol.bifurcation_lam_rel)
            assert x.phi_rad == pytest.approx(y.phi_rad, abs=tol.bifurcation_lam_rel)
            assert x.tip_before_rad == pytest.approx(y.tip_before_rad, abs=tol.fold_tip)
            assert x.tip_after_rad == pytest.approx(y.tip_after_rad, abs=tol.fold_tip)


def _same_response(fast, ref, tol) -> None:  # type: ignore[no-untyped-def]
    np.testing.assert_allclose(fast.theta, ref.theta, rtol=0, atol=tol.engines_state)
    np.testing.assert_array_equal(fast.stable, ref.stable)
    np.testing.assert_array_equal(fast.branch, ref.branch)
    _same_events(fast.events, ref.events, tol)


RESPONSE_ROBOTS = [
    pytest.param(Robot(), REFERENCE_SWEEP_DEG, None, id="reference"),
    pytest.param(
        Robot(pattern=Pattern("square", 2.6), n=14, discretization="trapezoid"),
        REFERENCE_SWEEP_DEG,
        None,
        id="square150-trap",
    ),
    pytest.param(Robot(), [180, 200, 160, 180], None, id="pitchfork-start"),
    pytest.param(Robot(n=1), [0, 250, -250], None, id="n1"),
    pytest.param(Robot(n=300), [0, 250, 0], None, id="n300"),
    pytest.param(Robot.from_lambda(30.0, n=6), [0, 720, -30], None, id="lambda30"),
    pytest.param(Robot(), [0, 90, 300, 40], "ramps", id="magnitudes"),
]


@needs_c
@pytest.mark.parametrize(("robot_", "legs", "mags"), RESPONSE_ROBOTS)
def test_march_equals_the_numpy_path(robot_: Robot, legs, mags, tol) -> None:
    from amscr_ros.model import respond, sweep_path

    phis = sweep_path(legs, 1.0)
    field = None
    if mags == "ramps":  # magnitude and direction change together
        field = robot_.params.field_a_per_m * (0.6 + 0.4 * np.cos(3.0 * phis))
    ref = respond(robot_, phis, field, engine="numpy")
    fast = respond(robot_, phis, field, engine="c")
    _same_response(fast, ref, tol)


@needs_c
def test_branch_follower_with_either_engine(tol) -> None:
    from amscr_ros.model import BranchFollower, sweep_path

    robot_ = Robot(pattern=Pattern("linear", 1.6))
    phis = sweep_path([0, 300, -200], 3.0)
    fields = robot_.params.field_a_per_m * np.where(np.arange(phis.size) % 7 == 3, 0.5, 1.0)
    followers = {e: BranchFollower(robot_, engine=e) for e in ("numpy", "c")}
    for phi, field in zip(phis, fields, strict=True):
        snaps = {e: f.update(phi, field) for e, f in followers.items()}
        _same_events(snaps["c"], snaps["numpy"], tol)
        np.testing.assert_allclose(
            followers["c"].theta, followers["numpy"].theta, rtol=0, atol=tol.engines_state
        )
    assert followers["c"].branch == followers["numpy"].branch > 0


@needs_c
def test_follow_relaxes_an_unstable_start_as_the_numpy_path(tol) -> None:
    """Straight with the field behind it, above buckling: a saddle the start leaves."""
    from amscr_ros.model.continuation import follow

    robot_ = Robot()
    phis = np.pi + np.radians(np.linspace(0.0, 30.0, 7))
    lams = np.full(phis.size, robot_.lam)
    runs = {
        e: follow(np.zeros(robot_.n), robot_.psi, robot_.weights, phis, lams, engine=e)
        for e in ("numpy", "c")
    }
    fast, ref = runs["c"], runs["numpy"]
    np.testing.assert_allclose(fast.theta, ref.theta, rtol=0, atol=tol.engines_state)
    np.testing.assert_array_equal(fast.branch, ref.branch)
    kinds = ["bifurcation", "snap"]  # the start leaves the saddle; the sweep passes 208 deg
    assert [e.kind for e in fast.events] == [e.kind for e in ref.events] == kinds
    assert fast.theta[0, -1] > 0  # toward a positive tip angle


@needs_c
@pytest.mark.parametrize("stop", [False, True])
def test_a_segment_beyond_the_step_limit_goes_to_the_numpy_path(
    monkeypatch: pytest.MonkeyPatch, stop: bool, tol
) -> None:
    from amscr_ros.model import continuation, sweep_path

    robot_ = Robot()
    phis = sweep_path([0, 250], 5.0)  # waypoints 5 deg apart: adaptive steps near the fold
    lams = np.full(phis.size, robot_.lam)
    start = continuation.follow(
        np.zeros(robot_.n), robot_.psi, robot_.weights, np.zeros(21),
        np.linspace(0.0, robot_.lam, 21), engine="numpy",
    ).theta[-1]  # fmt: skip
    ref = continuation.follow(
        start, robot_.psi, robot_.weights, phis, lams, stop_at_fold=stop, engine="numpy"
    )
    monkeypatch.setattr(continuation, "MAX_ADAPTIVE_STEPS", 1)
    fast = continuation.follow(
        start, robot_.psi, robot_.weights, phis, lams, stop_at_fold=stop, engine="c"
    )
    assert fast.reached == ref.reached
    np.testing.assert_allclose(
        fast.theta[: ref.reached], ref.theta[: ref.reached], rtol=0, atol=tol.engines_state
    )
    assert [e.kind for e in fast.events] == [e.kind for e in ref.events]


@needs_c
def test_march_work_per_waypoint_is_capped(tol) -> None:
    from amscr_ros.model import ContinuationOptions, sweep_path
    from amscr_ros.model.continuation import follow, kernel_options

    robot_ = Robot()
    ramp = follow(
        np.zeros(robot_.n), robot_.psi, robot_.weights, np.zeros(21),
        np.linspace(0.0, robot_.lam, 21),
    )  # fmt: skip
    phis = sweep_path(REFERENCE_SWEEP_DEG, 0.5)
    theta = ramp.theta[-1].copy()
    out = np.empty((phis.size, robot_.n))
    status, _, _, iterations, events = accel.compiled().march(
        theta, robot_.psi, robot_.weights / robot_.n**2, phis, np.full(phis.size, robot_.lam),
            out, 0, 0.0, True, False, kernel_options(ContinuationOptions()),
    )  # fmt: skip
    assert status == 0 and len(events) == 4
    assert iterations / phis.size < tol.march_newton_per_waypoint


# --- workspaces ------------------------------------------------------------------------

WORKSPACE_ROBOTS = [
    pytest.param(Robot(), id="uniform"),
    pytest.param(Robot(pattern=Pattern("linear", float(np.radians(102.4)))), id="linear"),
    pytest.param(Robot(pattern=Pattern("sinusoidal", float(np.radians(170)))), id="sin170"),
    pytest.param(Robot(n=60, discretization="trapezoid"), id="n60-trap"),
    pytest.param(Robot.from_lambda(30.0), id="lambda30"),
    pytest.param(Robot.from_lambda(0.5), id="no-snap"),
    pytest.param(Robot(n=1), id="n1"),
]


@needs_c
@pytest.mark.parametrize("robot_", WORKSPACE_ROBOTS)
def test_workspace_kernel_equals_the_numpy_path(robot_: Robot, tol) -> None:
    from amscr_ros.model import workspace

    ref = workspace(robot_, engine="numpy").as_dict()
    fast = workspace(robot_, engine="c").as_dict()
    assert ref.keys() == fast.keys()
    for key, value in ref.items():
        if value is None:
            assert fast[key] is None, key
            continue
        gap = fast[key] - value
        if key.startswith("phi_at_max") and ref["snap_plus_phi_deg"] is None:
            # a branch that never ends is periodic: its extreme recurs every turn, and
            # which turn's sample is largest is decided by round-off
            gap = (gap + 180.0) % 360.0 - 180.0
        assert abs(gap) <= np.degrees(tol.engines_state), key


@needs_c
def test_psi_tip_scan_with_either_engine(tol) -> None:
    from amscr_ros.model import scan_tip_angle

    tips = np.radians(np.arange(0.0, 181.0, 15.0))
    ref = scan_tip_angle(Robot(), tips, sides=(1, -1), engine="numpy").workspaces
    fast = scan_tip_angle(Robot(), tips, sides=(1, -1), engine="c").workspaces
    for part in ("tip_at_zero", "max_plus", "max_minus", "snap_plus_phi", "snap_minus_phi"):
        np.testing.assert_allclose(
            getattr(fast, part), getattr(ref, part), rtol=0, atol=tol.workspace_agree
        )


@needs_c
def test_workspace_robot_handed_back_by_the_kernel_is_computed_by_numpy(
    monkeypatch: pytest.MonkeyPatch, tol
) -> None:
    from amscr_ros.model import continuation, workspace

    ref = workspace(Robot(), engine="numpy")
    monkeypatch.setattr(continuation, "MAX_ADAPTIVE_STEPS", 1)
    fast = workspace(Robot(), engine="c")
    assert fast.max_plus == pytest.approx(ref.max_plus, abs=tol.engines_state)
    assert fast.snap_minus_phi == pytest.approx(ref.snap_minus_phi, abs=tol.engines_fold_phi)


# --- folds located exactly at every n ----------------------------------------------------


@pytest.mark.parametrize("engine", ["numpy", pytest.param("c", marks=needs_c)])
@pytest.mark.parametrize(("n", "discretization"), [(60, "trapezoid"), (120, "paper")])
def test_fold_is_exact_above_n_48(n: int, discretization: str, engine: str, tol, ref) -> None:
    """The snap's tip and phi are the fold of the extended system's.

    Issue 9: above n = 48 the fold was only bracketed, 1e-3 deg off.
    """
    from amscr_ros.model import workspace
    from amscr_ros.model.continuation import follow

    robot_ = Robot(n=n, discretization=discretization)
    ws = workspace(robot_, engine=engine)
    # the reference fold, from the last 2 deg sample before the snap
    ramp = follow(
        np.zeros(n), robot_.psi, robot_.weights, np.zeros(21), np.linspace(0.0, robot_.lam, 21)
    )
    phis = np.arange(0.0, ws.snap_plus_phi, np.radians(2.0))
    path = follow(ramp.theta[-1], robot_.psi, robot_.weights, phis, np.full(phis.size, robot_.lam))
    phi_f, theta_f, resid = ref.fold(robot_, path.theta[-1], phis[-1])
    assert resid < tol.fold_residual
    assert ws.snap_plus_tip == pytest.approx(theta_f[-1], abs=tol.exact_fold_tip)
    assert ws.snap_plus_phi == pytest.approx(phi_f, abs=tol.fold_phi)


@needs_c
@pytest.mark.slow  # a compile (three SIMD versions) of about a minute on a loaded machine
def test_a_build_without_openmp_runs_on_one_thread(tmp_path, monkeypatch, tol) -> None:  # type: ignore[no-untyped-def]
    """setup.py's fallback when the compiler has no OpenMP (forced: AMSCR_NO_OPENMP=1)."""
    import importlib.util
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    env = dict(os.environ, AMSCR_NO_OPENMP="1")
    out = subprocess.run(
        [sys.executable, "setup.py", "-q", "build_ext", "--build-lib", str(tmp_path),
         "--build-temp", str(tmp_path / "tmp")],
        cwd=repo, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "run on one thread" in out.stdout
    (so,) = (tmp_path / "amscr_ros" / "model").glob("_ckernels*.so")
    spec = importlib.util.spec_from_file_location("amscr_ros.model._ckernels", so)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.info()["openmp"] is False
    monkeypatch.setattr(accel, "_CK", accel.check_module(module)[0])
    monkeypatch.setattr("amscr_ros.model.maps.compiled", accel.compiled)
    grid = grid_deg(-360.0, 360.0, 10.0, "grid")
    one = energy_map(Robot(), grid, grid, engine="c")
    ref = energy_map(Robot(), grid, grid, engine="numpy")
    np.testing.assert_allclose(one.total, ref.total, rtol=0, atol=tol.engines_energy)
