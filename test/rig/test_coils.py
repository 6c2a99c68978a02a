"""Coil kernels: K round trips, the in-plane convention, the current limit, rig.yaml."""

from __future__ import annotations

import numpy as np
import pytest

from amscr_ros.errors import InputError
from amscr_ros.rig.coils import (
    DEFAULT_COIL_CONSTANT,
    CoilCalibration,
    RigConfig,
    currents_for_field,
    field_from_currents,
    field_magnitude_direction,
    in_plane_field,
    limit_currents,
    load_rig_config,
)
from amscr_ros.rig.errors import CoilError, RigConfigError

RTOL = 1e-12  # linear algebra on well-conditioned 3x3 matrices
LIMIT = 20.0


def random_k(rng: np.random.Generator) -> np.ndarray:
    """A plausible rig K: per-axis gains around 2500 (A/m)/A with a few % cross-coupling."""
    return np.diag(DEFAULT_COIL_CONSTANT * rng.uniform(0.5, 1.5, 3)) + 100.0 * rng.normal(
        size=(3, 3)
    )


def test_round_trip_random_k_batched() -> None:
    rng = np.random.default_rng(1)
    for _ in range(20):
        k = random_k(rng)
        currents = rng.uniform(-20.0, 20.0, size=(4, 5, 3))
        field = field_from_currents(k, currents)
        assert field.shape == (4, 5, 3)
        np.testing.assert_allclose(field[1, 2], k @ currents[1, 2], rtol=RTOL)
        np.testing.assert_allclose(currents_for_field(k, field), currents, rtol=1e-10, atol=1e-12)
        cal = CoilCalibration(k)
        np.testing.assert_allclose(
            cal.currents(cal.field(currents)), currents, rtol=1e-10, atol=1e-12
        )


def test_default_calibration_is_diagonal_2500() -> None:
    cal = CoilCalibration()
    np.testing.assert_array_equal(cal.matrix, np.diag([2500.0] * 3))
    np.testing.assert_allclose(cal.field([20.0, 0.0, 0.0]), [50_000.0, 0.0, 0.0])
    assert CoilCalibration.diagonal(2500.0) == cal
    assert not cal.matrix.flags.writeable


@pytest.mark.parametrize(
    ("matrix", "match"),
    [
        (np.zeros((3, 3)), "condition number"),
        (np.diag([2500.0, 2500.0, 0.0]), "condition number"),
        (np.diag([2500.0, 2500.0, 1.0]), "condition number"),
        (np.diag([2500.0, np.nan, 2500.0]), "finite, got nan"),
        (np.eye(2), "3x3"),
        ("2500", "must be numbers"),
    ],
)
def test_invalid_calibration(matrix: object, match: str) -> None:
    with pytest.raises(CoilError, match=match):
        CoilCalibration(matrix)  # type: ignore[arg-type]


def test_in_plane_convention() -> None:
    h = in_plane_field(30_000.0, np.array([0.0, np.pi / 2, -np.pi / 2, np.pi]))
    np.testing.assert_allclose(
        h, [[0, 30_000, 0], [-30_000, 0, 0], [30_000, 0, 0], [0, -30_000, 0]], atol=1e-9
    )


def test_in_plane_inverse_and_unwrapping() -> None:
    rng = np.random.default_rng(2)
    mag = rng.uniform(0.0, 5e4, 50)
    phi = rng.uniform(-20.0, 20.0, 50)
    m, d = field_magnitude_direction(
        in_plane_field(mag, phi), reference_rad=phi + rng.uniform(-3.0, 3.0, 50)
    )
    np.testing.assert_allclose(m, mag, rtol=RTOL)
    np.testing.assert_allclose(d, phi, atol=1e-9)
    _, wrapped = field_magnitude_direction(in_plane_field(1.0, 3.0 * np.pi))
    assert -np.pi < wrapped <= np.pi
    mag0, d0 = field_magnitude_direction(np.zeros(3), reference_rad=7.0)
    assert mag0 == 0.0 and d0 == 7.0


@pytest.mark.parametrize(
    ("mag", "phi", "match"),
    [(-1.0, 0.0, ">= 0"), (np.nan, 0.0, "magnitude.*nan"), (1.0, np.inf, "direction.*inf")],
)
def test_in_plane_field_rejects(mag: float, phi: float, match: str) -> None:
    with pytest.raises(CoilError, match=match):
        in_plane_field(mag, phi)


def test_limit_keeps_small_vectors() -> None:
    out = limit_currents([3.0, -12.0, 19.99], LIMIT)
    np.testing.assert_array_equal(out.currents_a, [3.0, -12.0, 19.99])
    assert out.scale == 1.0 and not out.saturated


def test_limit_scales_whole_vector_and_flags() -> None:
    req = np.array([10.0, -40.0, 5.0])
    out = limit_currents(req, LIMIT)
    assert out.saturated and out.scale == pytest.approx(0.5)
    assert np.max(np.abs(out.currents_a)) == pytest.approx(LIMIT, rel=1e-15)
    np.testing.assert_allclose(
        out.currents_a / np.linalg.norm(out.currents_a), req / np.linalg.norm(req), rtol=RTOL
    )


def test_limit_never_exceeded_random_and_huge() -> None:
    rng = np.random.default_rng(3)
    batch = np.concatenate(
        [
            rng.normal(scale=30.0, size=(5000, 3)),
            rng.normal(size=(2000, 3)) * 10.0 ** rng.uniform(-300, 300, size=(2000, 1)),
            np.array(
                [[1e308, -1e308, 1e308], [LIMIT * (1 + 1e-16), 0, 0], [5e-324, 0, 0], [0, 0, 0]]
            ),
        ]
    )
    out = limit_currents(batch, LIMIT)
    assert np.all(np.isfinite(out.currents_a))
    assert np.all(np.abs(out.currents_a) <= LIMIT)
    assert np.all(out.saturated == (np.max(np.abs(batch), axis=1) > LIMIT))
    assert np.all((out.scale > 0) & (out.scale <= 1))


@pytest.mark.parametrize(
    ("currents", "match"),
    [
        ([np.nan, 0, 0], "nan at index"),
        ([0, np.inf, 0], "inf"),
        ([0, 0, -np.inf], "-inf"),
        ([1.0, 2.0], "shape"),
    ],
)
def test_limit_rejects_non_finite(currents: list[float], match: str) -> None:
    with pytest.raises(CoilError, match=match):
        limit_currents(currents, LIMIT)


@pytest.mark.parametrize("limit", [0.0, -1.0, np.nan, np.inf, True])
def test_limit_rejects_bad_limit(limit: float) -> None:
    with pytest.raises(CoilError, match="current limit"):
        limit_currents([1.0, 0.0, 0.0], limit)


def test_errors_are_input_errors() -> None:
    with pytest.raises(InputError):
        limit_currents([np.nan] * 3)
    with pytest.raises(ValueError):
        limit_currents([np.nan] * 3)


def test_shipped_rig_config_loads() -> None:
    cfg = load_rig_config()
    assert cfg == RigConfig()
    assert cfg.current_limit_a == 20.0 and cfg.working_field_a_per_m == 30_000.0
    assert cfg.command_timeout_s == 0.5
    assert (
        cfg.working_field_a_per_m * cfg.calibration.max_in_plane_current_per_field()
        == pytest.approx(12.0)
    )


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("current_limt_a: 20\n", "unknown key 'current_limt_a'; known keys: coil_constant_matrix"),
        ("current_limit_a: -1\n", r"current_limit_a must be in \[0.01, 10000\] A, got -1"),
        ("ramp_tau_s: .nan\n", "ramp_tau_s must be a finite number"),
        ("working_field_a_per_m: 60000\n", "working_field_a_per_m must be in"),
        ("coil_constant_matrix: [[1000, 0, 0], [0, 1000, 0], [0, 0, 1000]]\n", "needs up to 30 A"),
        ("coil_constant_matrix: [[1, 0], [0, 1]]\n", "3x3"),
        ("current_limit_a: [20\n", "YAML syntax error at line"),
        ("current_limit_a: 1.0e-320\n", r"current_limit_a must be in \[0.01, 10000\] A"),
        (
            "coil_constant_matrix: [[1.0e-300, 0, 0], [0, 1.0e-300, 0], [0, 0, 1.0e-300]]\n",
            r"coil constants \(singular values\) in \[1, 1e\+07\]",
        ),
        ("safe_ramp_s: 0.5\n", r"safe_ramp_s must be in \[0.001, 0.2\] s, got 0.5"),
        ("safe_ramp_s: 0\n", r"safe_ramp_s must be in \[0.001, 0.2\] s"),
        ("overcurrent_margin_a: 5.0\n", r"overcurrent_margin_a must be in \[0.001, 2\] A"),
        ("command_timeout_s: .inf\n", None),  # documented as valid: the watchdog off
    ],
)
def test_rig_config_errors(tmp_path, text: str, match: str | None) -> None:
    path = tmp_path / "rig.yaml"
    path.write_text(text)
    if match is None:
        load_rig_config(path)
        return
    with pytest.raises(RigConfigError, match=match) as info:
        load_rig_config(path)
    assert str(path) in str(info.value)


def test_rig_config_missing_file(tmp_path) -> None:
    with pytest.raises(RigConfigError, match="rig config file not found"):
        load_rig_config(tmp_path / "nope.yaml")


def test_the_smallest_current_limit_says_why() -> None:
    from amscr_ros.rig.coils import smallest_current_limit_a

    smallest, why = smallest_current_limit_a(RigConfig())
    assert smallest == pytest.approx(12.0) and "working field 30000 A/m" in why
    weak = RigConfig(current_limit_a=3.0, working_field_a_per_m=2000.0)  # needs 0.8 A
    smallest, why = smallest_current_limit_a(weak)
    assert smallest == pytest.approx(2.0) and "overcurrent_margin_a" in why and "10 %" in why
