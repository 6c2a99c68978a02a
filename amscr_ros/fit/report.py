"""What a fit hands back: the fitted robot file, a rig calibration suggestion, plots, text.

- :func:`robot_yaml_text` writes a robot in the schema of ``config/robots/*.yaml``
  (:func:`amscr_ros.rig.robot_config.load_robot` reads it back, so ``--robot FILE`` and
  the predictor's ``robot`` parameter accept it). Only robot properties go there: Lambda
  (as M), psi_tip and n.
- The field offset and the gains belong to the rig, not to the robot:
  :func:`rig_suggestion` turns them into the coil constant matrix K the rig really has,
  ``K_true = Rz(field_offset) diag(gain_x, gain_y, 1) K_model``, written by
  :func:`write_rig_suggestion` as a complete ``config/rig.yaml`` (the coil driver's
  ``rig_config`` parameter and :func:`amscr_ros.rig.coils.load_rig_config` read it). With
  it the driver produces the field it is asked for and the recorded field is the true one.
- The camera offset belongs to the camera calibration (the tracker's notion of the rig's
  +y in the image): it is reported, with the correction of the camera's roll.
- :func:`format_summary`, :func:`result_json` and :func:`plot_fit` for the command line.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from amscr_ros.fit.estimate import FitResult
from amscr_ros.fit.parameters import PARAMETERS
from amscr_ros.model import Robot

RIG_OWNED = ("field_offset_deg", "gain_x", "gain_y")
"""Parameters that belong to the coil calibration."""


# ----------------------------------------------------------------------- robot file
def robot_yaml_text(robot: Robot, *, description: str = "") -> str:
    """``robot`` as a config/robots YAML document (read back by ``load_robot``)."""
    import yaml

    pat = robot.pattern
    pattern: dict[str, Any]
    if pat.name == "custom":
        values = pat(np.linspace(0.0, 1.0, len(pat.samples_rad)))
        pattern = {"name": "custom", "samples_deg": [float(np.degrees(v)) for v in values]}
    elif pat.name == "uniform":
        pattern = {"name": "uniform"}
    else:
        pattern = {"name": pat.name, "tip_deg": float(np.degrees(pat(1.0) - pat(0.0)))}
        if pat.scale != 1.0 or pat.offset_rad != 0.0:
            values = pat(np.linspace(0.0, 1.0, 101))
            pattern = {"name": "custom", "samples_deg": [float(np.degrees(v)) for v in values]}
    p = robot.params
    data = {
        "name": robot.name,
        "description": description or f"robot {robot.name}",
        "pattern": pattern,
        "n": int(robot.n),
        "discretization": robot.discretization,
        "params": {
            "youngs_modulus_pa": float(p.youngs_modulus_pa),
            "width_mm": float(p.width_m * 1e3),
            "thickness_mm": float(p.thickness_m * 1e3),
            "free_length_mm": float(p.free_length_m * 1e3),
            "clamped_length_mm": float(p.clamped_length_m * 1e3),
            "magnetization_a_per_m": float(p.magnetization_a_per_m),
            "field_a_per_m": float(p.field_a_per_m),
        },
    }
    return str(yaml.safe_dump(data, sort_keys=False, width=88, allow_unicode=True))


def _estimate_line(name: str, result: FitResult) -> str:
    e = result.estimates[name]
    unit = f" {e.unit}" if e.unit else ""
    return f"{name} = {e.value:.6g}{unit} (95 % {e.low:.6g} .. {e.high:.6g})"


def fitted_description(result: FitResult, *, command: str = "") -> str:
    """The ``description`` of a fitted robot file: what was fitted, to what, and how."""
    bags = ", ".join(r.name for r in result.runs)
    robot_part = [
        n
        for n in result.estimates
        if PARAMETERS.get(n, None) is None or PARAMETERS[n].owner == "robot"
    ]
    values = "; ".join(_estimate_line(n, result) for n in robot_part)
    text = (
        f"{result.initial_robot.name} fitted to {bags}: {values}. Residual RMS "
        f"{result.rms_before_deg:.2f} deg configured, {result.rms_after_deg:.2f} deg fitted."
    )
    rig = [n for n in RIG_OWNED + ("camera_offset_deg", "delay_s") if n in result.estimates]
    if rig:
        text += " Fitted with the rig's " + "; ".join(_estimate_line(n, result) for n in rig)
        text += " (not part of the robot: see the rig calibration suggestion)."
    if command:
        text += f" Reproduce with `{command}`."
    return text


def write_robot_file(result: FitResult, path: Path | str, *, command: str = "") -> Path:
    """Write the fitted robot (config/robots schema); returns the path."""
    out = Path(path)
    out.write_text(
        robot_yaml_text(result.robot, description=fitted_description(result, command=command)),
        encoding="utf-8",
    )
    return out


# ---------------------------------------------------------------------- rig side
def rig_suggestion(result: FitResult, rig: Any) -> dict[str, Any] | None:
    """The rig.yaml a user can apply: ``rig`` with K corrected by the fitted field errors.

    Returns None when no rig parameter was fitted. Otherwise a mapping in the layout of
    ``config/rig.yaml`` (every key), with ``coil_constant_matrix`` =
    ``Rz(field_offset) diag(gain_x, gain_y, 1) K``.
    """
    if not any(n in result.free for n in RIG_OWNED):
        return None
    from amscr_ros.rig.coils import RIG_CONFIG_KEYS

    p = result.point
    c, s = math.cos(p.field_offset_rad), math.sin(p.field_offset_rad)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    k_true = rz @ np.diag([p.gain_x, p.gain_y, 1.0]) @ np.asarray(rig.calibration.matrix)
    out: dict[str, Any] = {}
    for key in RIG_CONFIG_KEYS:
        if key == "coil_constant_matrix":
            out[key] = [[float(v) for v in row] for row in k_true]
        else:
            value = float(getattr(rig, key))
            out[key] = value if math.isfinite(value) else ".inf"
    return out


def write_rig_suggestion(
    result: FitResult, rig: Any, path: Path | str, *, source: str = "config/rig.yaml"
) -> Path | None:
    """Write :func:`rig_suggestion` as YAML (None when nothing rig-side was fitted)."""
    import yaml

    data = rig_suggestion(result, rig)
    if data is None:
        return None
    lines = [
        f"# Coil calibration suggested by `amscr fit` ({', '.join(r.name for r in result.runs)}).",
        f"# Starts from {source}; K = Rz(field_offset) diag(gain_x, gain_y, 1) K_model with",
    ]
    for name in RIG_OWNED:
        if name in result.estimates:
            lines.append(f"#   {_estimate_line(name, result)}")
    lines += [
        "# Apply it as the rig's calibration (copy over config/rig.yaml, or give it to the",
        "# coil driver: rig_config:=THIS_FILE) and record again: the recorded field is then",
        "# the true one, and a refit should find no field offset and unit gains.",
    ]
    text = "\n".join(lines) + "\n" + yaml.safe_dump(data, sort_keys=False, width=88)
    text = text.replace("'.inf'", ".inf")
    out = Path(path)
    out.write_text(text, encoding="utf-8")
    return out


def camera_note(result: FitResult) -> str:
    """How to correct the camera for the fitted camera offset ('' when not fitted)."""
    e = result.estimates.get("camera_offset_deg")
    if e is None:
        return ""
    return (
        f"camera: measured tip angles are {e.value:+.3f} deg (95 % {e.low:+.3f} .. "
        f"{e.high:+.3f}) off the true ones; correct the camera calibration's roll by "
        f"{-e.value:+.3f} deg (amscr camera-calibrate), or subtract it from the tracker's angles"
    )


# ------------------------------------------------------------------------ summaries
def _fmt(v: float, digits: int = 6) -> str:
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}g}"


def format_summary(result: FitResult) -> str:
    """The fit as text: estimates with intervals, correlations, RMS, snaps, notes."""
    lines = [
        f"fit of {result.initial_robot.name} to {len(result.runs)} run(s): "
        + ", ".join(f"{r.name} ({r.n} samples)" for r in result.runs),
        f"{'parameter':<24}{'configured':>12}{'fitted':>12}{'95 % interval':>28}   bootstrap",
    ]
    for name, e in result.estimates.items():
        unit = (
            f" {e.unit}"
            if e.unit and not name.endswith("_" + e.unit.replace("/", "_per_").lower())
            else ""
        )
        interval = f"{_fmt(e.low)} .. {_fmt(e.high)}"
        boot = (
            ""
            if not math.isfinite(e.bootstrap[0])
            else f"{_fmt(e.bootstrap[0])} .. {_fmt(e.bootstrap[1])}"
        )
        wider = (
            " (wider: used)"
            if math.isfinite(e.bootstrap[0])
            and (e.bootstrap[1] - e.bootstrap[0]) > (e.jacobian[1] - e.jacobian[0]) * 1.05
            else ""
        )
        lines.append(
            f"{name + unit:<24}{_fmt(e.initial):>12}{_fmt(e.value):>12}{interval:>28}"
            f"   {boot}{wider}"
        )
    if len(result.correlated_names) > 1:
        lines.append("correlations:")
        names = result.correlated_names
        width = max(len(n) for n in names) + 2
        lines.append(" " * width + "".join(f"{n[:12]:>13}" for n in names))
        for i, a in enumerate(names):
            lines.append(
                f"{a:<{width}}"
                + "".join(f"{result.correlation[i, k]:>13.3f}" for k in range(len(names)))
            )
    for a, b, rho in result.not_separable:
        lines.append(
            f"not separable from these runs: {a} and {b} (correlation {rho:+.3f}); "
            "an experiment that identifies them: docs/fit.md"
        )
    s = result.samples
    lines.append(
        f"residual RMS: {_fmt(result.rms_before_deg, 3)} deg configured -> "
        f"{_fmt(result.rms_after_deg, 3)} deg fitted over {s['fitted']} fitted samples "
        f"({_fmt(result.rms_all_before_deg, 3)} -> {_fmt(result.rms_all_after_deg, 3)} deg with "
        f"the {s['snap_window']} samples near snaps); measurement noise "
        f"{_fmt(result.sigma_deg, 3)} deg; {s['transient']} transient samples not fitted"
    )
    if result.snaps:
        lines.append("snaps (field direction, deg):   measured   configured   fitted")
        for sn in result.snaps:
            lines.append(
                f"  {sn.run[:22]:<22} t {sn.t_s:7.2f} s {sn.phi_deg:10.2f} "
                f"{_fmt(sn.initial_phi_deg, 6):>12} {_fmt(sn.fitted_phi_deg, 6):>8}"
                f"   (tip {sn.tip_before_deg:.1f} -> {sn.tip_after_deg:.1f})"
            )
        lines.append(f"  fold-time chi2 per snap: {_fmt(result.snap_chi2, 3)} (1 = frame-limited)")
    if result.unmatched_predicted:
        lines.append(
            f"note: the fitted model snaps {result.unmatched_predicted} time(s) where the run "
            "did not"
        )
    if result.n_profile:
        lines.append(
            "n profile (cost): " + ", ".join(f"{n}: {c:.1f}" for n, c in result.n_profile)
        )
    cam = camera_note(result)
    if cam:
        lines.append(cam)
    lines.extend(f"note: {n}" for n in result.notes)
    lines.append(
        f"{'converged' if result.success else 'NOT converged'}: {result.message} "
        f"({result.nfev} model evaluations, {result.elapsed_s:.1f} s; bootstrap: "
        f"{result.bootstrap_kind})"
    )
    return "\n".join(lines)


def result_json(
    result: FitResult,
    *,
    robot_file: Path | None,
    rig_file: Path | None,
    plots: Sequence[Path] = (),
) -> dict[str, Any]:
    """The JSON of ``amscr fit --json`` (see docs/fit.md for the keys)."""
    rig = None
    if rig_file is not None:
        rig = {"file": str(rig_file)}
    return {
        "success": bool(result.success),
        "message": result.message,
        "robot": result.initial_robot.name,
        "bags": [str(r.path) for r in result.runs],
        "free": list(result.free),
        "parameters": {name: e.as_dict() for name, e in result.estimates.items()},
        "fixed": {
            name: spec.to_display(result.point.value(name))
            for name, spec in PARAMETERS.items()
            if name not in result.free
        },
        "correlation": {
            "names": list(result.correlated_names),
            "matrix": np.asarray(result.correlation).tolist(),
        },
        "not_separable": [
            {"a": a, "b": b, "correlation": rho} for a, b, rho in result.not_separable
        ],
        "rms_before_deg": result.rms_before_deg,
        "rms_after_deg": result.rms_after_deg,
        "rms_all_before_deg": result.rms_all_before_deg,
        "rms_all_after_deg": result.rms_all_after_deg,
        "sigma_deg": result.sigma_deg,
        "snap_chi2": result.snap_chi2,
        "snaps": [s.as_dict() for s in result.snaps],
        "unmatched_predicted_snaps": result.unmatched_predicted,
        "samples": dict(result.samples),
        "n_profile": [{"n": n, "cost": c} for n, c in result.n_profile],
        "robot_file": str(robot_file) if robot_file is not None else None,
        "rig_calibration_file": str(rig_file) if rig_file is not None else None,
        "rig_calibration": rig,
        "camera": camera_note(result) or None,
        "plots": [str(p) for p in plots],
        "bootstrap": result.bootstrap_kind,
        "model_evaluations": result.nfev,
        "elapsed_s": result.elapsed_s,
        "notes": list(result.notes),
    }


# ---------------------------------------------------------------------------- plots
def plot_fit(result: FitResult, out_dir: Path | str) -> list[Path]:
    """Two PNGs: the hysteresis loop (measured, configured, fitted) and residuals vs phi."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(out_dir)
    paths = []
    fig = Figure(figsize=(9.0, 6.0), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    colours = ("tab:blue", "tab:purple", "tab:cyan", "tab:olive", "tab:brown")
    for k, (run, pred, ipred, mask) in enumerate(
        zip(result.runs, result.predictions, result.initial_predictions, result.masks, strict=True)
    ):
        phi = np.degrees(run.phi_rec)
        meas = np.degrees(run.measured)
        tag = f" ({run.name})" if len(result.runs) > 1 else ""
        col = colours[k % len(colours)]
        ax.scatter(phi[mask], meas[mask], s=6, color=col, alpha=0.6, lw=0, label=f"measured{tag}")
        if (~mask).any():
            ax.scatter(
                phi[~mask],
                meas[~mask],
                s=10,
                facecolors="none",
                edgecolors="0.5",
                lw=0.6,
                label="not fitted (snap window, transient)" if k == 0 else None,
            )
        ax.plot(
            phi,
            np.degrees(ipred.tip),
            "--",
            color="0.45",
            lw=1.0,
            label="configured model" if k == 0 else None,
        )
        ax.plot(
            phi,
            np.degrees(pred.tip),
            "-",
            color="k",
            lw=1.0,
            label="fitted model" if k == 0 else None,
        )
    for n, sn in enumerate(result.snaps):
        ax.plot(
            [sn.phi_deg],
            [sn.tip_before_deg],
            "o",
            mfc="none",
            mec="tab:orange",
            ms=8,
            label="measured snap" if n == 0 else None,
        )
        if math.isfinite(sn.fitted_phi_deg):
            ax.axvline(
                sn.fitted_phi_deg,
                color="tab:orange",
                lw=0.6,
                alpha=0.6,
                label="fitted snap" if n == 0 else None,
            )
    ax.set_xlabel("recorded field direction φ (deg)")
    ax.set_ylabel("tip angle (deg)")
    ax.set_title(f"fit of {result.initial_robot.name}: hysteresis loop")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    path = out / "fit_hysteresis.png"
    fig.savefig(path, dpi=110)
    paths.append(path)

    fig = Figure(figsize=(9.0, 4.5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    limit = max(8.0 * result.sigma_deg, 2.0) if math.isfinite(result.sigma_deg) else 5.0
    clipped = 0
    for k, (run, pred, ipred, mask) in enumerate(
        zip(result.runs, result.predictions, result.initial_predictions, result.masks, strict=True)
    ):
        phi = np.degrees(run.phi_rec)
        before = np.degrees(run.measured - ipred.tip)
        after = np.degrees(run.measured - pred.tip)
        clipped += int(np.sum(np.abs(before[mask]) > limit))
        ax.scatter(
            phi[mask],
            np.clip(before[mask], -limit, limit),
            s=5,
            color="0.6",
            lw=0,
            label="configured" if k == 0 else None,
        )
        ax.scatter(
            phi[mask], after[mask], s=5, color="tab:blue", lw=0, label="fitted" if k == 0 else None
        )
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_ylim(-limit * 1.05, limit * 1.05)
    ax.set_xlabel("recorded field direction φ (deg)")
    ax.set_ylabel("measured - model (deg)")
    title = "residuals of the fitted samples"
    if clipped:
        title += f" ({clipped} configured residuals beyond ±{limit:.1f} deg drawn at the edge)"
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    path = out / "fit_residuals.png"
    fig.savefig(path, dpi=110)
    paths.append(path)
    return paths


__all__ = [
    "RIG_OWNED",
    "camera_note",
    "fitted_description",
    "format_summary",
    "plot_fit",
    "result_json",
    "rig_suggestion",
    "robot_yaml_text",
    "write_rig_suggestion",
    "write_robot_file",
]
