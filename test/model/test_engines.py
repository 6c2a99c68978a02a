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
