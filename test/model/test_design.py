"""Design tools.

Calibration to the 123 deg of model.md, the psi_tip scan and its plateau, pattern
comparison, and the fixation mold (geometry and files).
"""

from __future__ import annotations

import csv
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from amscr_ros.model import (
    Pattern,
    Robot,
    calibrate,
    compare_patterns,
    mold,
    scan_tip_angle,
    workspace,
)
from amscr_ros.model.robot import DEFAULT_MAGNETIZATION_A_PER_M

# --- calibration -------------------------------------------------------------------------


def test_calibration_reproduces_the_shipped_default(robot: Robot, tol) -> None:
    """model.md's table: the energy-based analysis gives 123 deg at n = 10 (paper, uniform)."""
    assert robot.n == 10 and robot.discretization == "paper" and robot.pattern.name == "uniform"
    assert robot.params.magnetization_a_per_m == DEFAULT_MAGNETIZATION_A_PER_M
    cal = calibrate(robot, np.radians(123.0))
    assert cal.lam == pytest.approx(robot.lam, rel=tol.calibration_lam_rel)
    assert cal.magnetization_a_per_m == pytest.approx(
        DEFAULT_MAGNETIZATION_A_PER_M, rel=tol.calibration_lam_rel
    )
    assert np.degrees(cal.achieved_rad) == pytest.approx(123.0, abs=tol.target_deg_abs)
    assert np.degrees(workspace(robot).max_plus) == pytest.approx(123.0, abs=tol.target_deg_abs)
    assert np.degrees(workspace(robot).max_minus) == pytest.approx(-123.0, abs=tol.target_deg_abs)


def test_calibration_hits_other_targets_and_is_monotone(robot: Robot, tol) -> None:
    lams = []
    for target in (100.0, 121.0):
        cal = calibrate(robot, np.radians(target))
        assert np.degrees(workspace(cal.robot).max_plus) == pytest.approx(
            target, abs=tol.target_deg_abs
        )
        lams.append(cal.lam)
    assert lams[0] < lams[1] < robot.lam


# --- psi_tip scan --------------------------------------------------------------------------


def test_scan_equals_workspace_of_the_same_robots(robot: Robot, tol) -> None:
    tips = np.radians([0.0, 45.0, 90.0, 135.0, 180.0])
    scan = scan_tip_angle(robot, tips, sides=(1, -1))
    for k, tip in enumerate(tips):
        ws = workspace(robot.with_(pattern=Pattern("linear", float(tip))))
        member = scan.workspaces.member(k)
        assert member.max_minus == pytest.approx(ws.max_minus, abs=tol.workspace_agree)
        assert member.max_plus == pytest.approx(ws.max_plus, abs=tol.workspace_agree)
        assert member.snap_minus_phi == pytest.approx(ws.snap_minus_phi, abs=tol.workspace_agree)
        assert member.snap_plus_phi == pytest.approx(ws.snap_plus_phi, abs=tol.workspace_agree)
    np.testing.assert_allclose(scan.abs_max_minus, np.abs(scan.workspaces.max_minus))
    # the default scan sweeps only the - side, with the same numbers
    minus_only = scan_tip_angle(robot, tips)
    np.testing.assert_allclose(
        minus_only.workspaces.max_minus,
        scan.workspaces.max_minus,
        rtol=0,
        atol=tol.workspace_agree,
    )


def test_scan_plateau_contains_the_optimum(robot: Robot, tol) -> None:
    tips = np.radians(np.arange(0.0, 181.0, 2.0))
    scan = scan_tip_angle(robot, tips)
    best = scan.abs_max_minus.max()
    assert scan.optimal_tip == tips[int(np.argmax(scan.abs_max_minus))]
    assert abs(scan.optimal_max_minus) == best
    lo, hi = scan.plateau
    assert lo <= scan.optimal_tip <= hi
    inside = (tips >= lo) & (tips <= hi)
    assert np.all(best - scan.abs_max_minus[inside] <= np.radians(tol.plateau_deg))
    # the plateau is maximal: its neighbours are more than 0.1 deg below the optimum
    k_lo, k_hi = np.flatnonzero(inside)[[0, -1]]
    for k in (k_lo - 1, k_hi + 1):
        if 0 <= k < tips.size:
            assert best - scan.abs_max_minus[k] > np.radians(tol.plateau_deg)
    # the asymmetric pattern enlarges |theta_max-| beyond the conventional robot's
    assert best > abs(workspace(robot).max_minus) + np.radians(5)


def test_compare_patterns_keys_and_values(robot: Robot, tol) -> None:
    tip = np.radians(90.0)
    out = compare_patterns(robot, tip)
    assert list(out) == ["uniform", "linear", "square", "exponential", "sinusoidal"]
    for name, ws in out.items():
        pattern = Pattern(name, 0.0 if name == "uniform" else float(tip))
        ref = workspace(robot.with_(pattern=pattern))
        assert ws.max_minus == pytest.approx(ref.max_minus, abs=tol.round_off)
    assert out["uniform"].max_minus == pytest.approx(-out["uniform"].max_plus, abs=tol.round_off)
    assert set(compare_patterns(robot, tip, ("square", "linear"))) == {"square", "linear"}


# --- mold ------------------------------------------------------------------------------


def _fit_circle(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    a = np.column_stack([2 * x, 2 * y, np.ones_like(x)])
    c, *_ = np.linalg.lstsq(a, x**2 + y**2, rcond=None)
    xc, yc = c[0], c[1]
    r = float(np.sqrt(c[2] + xc**2 + yc**2))
    resid = float(np.abs(np.hypot(x - xc, y - yc) - r).max())
    return float(xc), float(yc), r, resid


@pytest.mark.parametrize("tip_deg", [30.0, 90.0, 180.0, -120.0])
def test_linear_mold_spanning_the_sample_is_a_circular_arc(tip_deg: float, tol) -> None:
    tip = np.radians(tip_deg)
    robot = Robot(pattern=Pattern("linear", float(tip)))
    total_mm = (robot.params.free_length_m + robot.params.clamped_length_m) * 1e3
    radius = total_mm / abs(tip)
    m = mold(robot, span="sample")
    assert m.arc_length_mm[0] == 0 and m.arc_length_mm[-1] == pytest.approx(total_mm)
    xc, yc, r, resid = _fit_circle(m.x_mm, m.y_mm)
    assert resid < tol.circle_residual_mm
    # trapezoid rule on K points: chord error |E| <= L h^2 kappa^2 / 12 (relative h^2 kappa^2 / 12)
    h = total_mm / (m.arc_length_mm.size - 1)
    bound = total_mm * h**2 / radius**2 / 12
    assert abs(r - radius) <= bound * radius / total_mm * 1.01 + 1e-12
    assert xc == pytest.approx(0.0, abs=bound) and yc == pytest.approx(
        np.sign(tip) * r, abs=1e-9
    )  # centre on the x = 0 axis
    # the groove ends at the analytic arc end
    x_end, y_end = radius * np.sin(abs(tip)), np.sign(tip) * radius * (1 - np.cos(tip))
    assert abs(m.x_mm[-1] - x_end) <= bound and abs(m.y_mm[-1] - y_end) <= bound
    fine = mold(robot, span="sample", points=20001)
    assert (
        abs(fine.x_mm[-1] - x_end) < tol.arc_fine_mm
        and abs(fine.y_mm[-1] - y_end) < tol.arc_fine_mm
    )
    np.testing.assert_allclose(m.psi_rad, tip * m.arc_length_mm / total_mm, rtol=0, atol=tol.exact)


def test_free_span_mold_starts_with_a_straight_lead_in(linear90: Robot, tol) -> None:
    m = mold(linear90)  # span = "free"
    clamp_mm = linear90.params.clamped_length_m * 1e3
    assert clamp_mm == 5.0
    lead = m.arc_length_mm <= clamp_mm + 1e-12
    assert lead.sum() > 10
    np.testing.assert_allclose(m.y_mm[lead], 0.0, atol=tol.exact)
    np.testing.assert_allclose(m.x_mm[lead], m.arc_length_mm[lead], rtol=tol.exact)
    np.testing.assert_allclose(m.psi_rad[lead], 0.0, atol=tol.exact)
    # past the lead-in the groove bends: psi follows the pattern over the free length
    past = ~lead
    s = (m.arc_length_mm[past] - clamp_mm) / (linear90.params.free_length_m * 1e3)
    np.testing.assert_allclose(m.psi_rad[past], linear90.pattern(s), rtol=0, atol=tol.exact)
    assert m.y_mm[-1] > 1.0
    assert m.width_mm == pytest.approx(linear90.params.thickness_m * 1e3)


def test_mold_files_in_tmp_path(linear90: Robot, tmp_path: Path, tol) -> None:
    m = mold(linear90, span="sample", points=301)
    csv_path = m.write_csv(tmp_path / "groove.csv")
    with csv_path.open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["l_mm", "x_mm", "y_mm", "psi_deg"]
    data = np.array(rows[1:], dtype=float)
    assert data.shape == (301, 4)
    np.testing.assert_allclose(data[:, 1], m.x_mm, atol=tol.csv_mm)
    np.testing.assert_allclose(data[:, 3], np.degrees(m.psi_rad), atol=tol.csv_mm)
    svg_path = m.write_svg(tmp_path / "mold.svg")
    text = svg_path.read_text()
    assert "<svg" in text
    root = ET.fromstring(text)
    assert root.tag.endswith("svg")
    assert re.fullmatch(r"[0-9.]+mm", root.attrib["width"]) and re.fullmatch(
        r"[0-9.]+mm", root.attrib["height"]
    )
    view = [float(v) for v in root.attrib["viewBox"].split()]
    assert view[2] == pytest.approx(float(root.attrib["width"][:-2]))
    ns = {"s": "http://www.w3.org/2000/svg"}
    assert root.find("s:polygon", ns) is not None and root.find("s:polyline", ns) is not None
    # the drawn centreline spans the groove's extent (mm, flipped y)
    pts = np.array(
        [p.split(",") for p in root.find("s:polyline", ns).attrib["points"].split()], dtype=float
    )
    assert np.ptp(pts[:, 0]) == pytest.approx(np.ptp(m.x_mm), abs=tol.svg_mm)
    assert np.ptp(pts[:, 1]) == pytest.approx(np.ptp(m.y_mm), abs=tol.svg_mm)
