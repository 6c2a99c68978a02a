"""Benchmarks of the fit (docs/fit.md): its speed, what runs identify, its intervals' honesty.

Sections (``amscr bench --only NAME``):

``fit``
    Time of ``fit_bags`` on one bag of the reference sweep (issue 10: <= 10 s on this
    machine), for the shipped robots on the simulated rig and for the shipped real
    recording.
``fit-identify``
    What a run identifies: standard errors and correlations of the parameters, on the
    reference sweep and on the identification sweep (config/experiments/identification.yaml).
``fit-coverage``
    The targets of issue 10: 20 simulated runs of the identification sweep with known
    errors (Lambda, psi_tip, per-axis field gains, coil-frame rotation, camera roll) and
    the realistic scene's noise (coil electronics, camera), measured by the tracker: how
    often each 95 % interval holds the truth, and Lambda's error. Long (about a minute
    per run); not part of a plain ``amscr bench``.
"""

from __future__ import annotations

import math
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from amscr_ros.bench.common import BenchOptions, SectionResult


def _sim(
    robot: Any,
    experiment: str,
    *,
    seed: int,
    measurement: str,
    scene: Any = None,
    bag: Path | None = None,
    configured: Any = None,
    roll_deg: float = 0.0,
    fps: float = 30.0,
) -> Any:
    from amscr_ros.fit import SimOptions, simulate_run
    from amscr_ros.rig.experiment import load_experiment

    options = SimOptions(
        measurement=measurement,
        noise_deg=0.3,
        seed=seed,
        camera_roll_rad=math.radians(roll_deg),
        fps=fps,
    )
    run = simulate_run(
        robot,
        load_experiment(experiment),
        scene=scene,
        options=options,
        configured_robot=configured,
        bag=bag,
    )
    return run, options


# ------------------------------------------------------------------------------ fit
def section_fit(options: BenchOptions) -> SectionResult:
    """How long a fit of one reference-sweep bag takes."""
    from amscr_ros.config_paths import repo_root
    from amscr_ros.fit import fit_bags
    from amscr_ros.rig.robot_config import load_robot

    repeats = 1 if options.quick else 3
    rows = []
    with tempfile.TemporaryDirectory(prefix="amscr_bench_fit_") as tmp:
        bags: list[tuple[str, Path]] = []
        for name in ("conventional", "linear_optimal"):
            bag = Path(tmp) / f"reference_{name}"
            _sim(
                load_robot(name),
                "reference_sweep",
                seed=0,
                measurement="truth" if options.quick else "tracker",
                bag=bag,
            )
            bags.append((f"reference sweep, {name}, simulated rig", bag))
        root = repo_root()
        shipped = (root / "bags" / "reference_short_sweep_conventional") if root else None
        if shipped is not None and shipped.exists():
            bags.append(("short sweep, conventional, shipped recording (ROS)", shipped))
        for label, bag in bags:
            times = []
            result = None
            for _ in range(repeats):
                t0 = time.perf_counter()
                result = fit_bags([bag])
                times.append(time.perf_counter() - t0)
            assert result is not None
            rows.append(
                {
                    "bag": label,
                    "samples": int(sum(r.n for r in result.runs)),
                    "snaps": int(result.samples["snaps"]),
                    "free": len(result.free),
                    "evaluations": int(result.nfev),
                    "time_s": statistics.median(times),
                    "lambda": result.estimates["lambda"].value,
                    "rms_deg": result.rms_after_deg,
                }
            )
    lines = [
        "## fit: time of one fit",
        "",
        "`fit_bags([BAG])` with the default options (free: "
        "lambda, psi_tip_deg where the pattern has one, field_offset_deg, camera_offset_deg, "
        "delay_s; 400 bootstrap resamples), reading the bag included, plots not; median of "
        f"{repeats}. Target (issue 10): one reference-sweep bag in <= 10 s.",
        "",
        "| bag | samples | snaps | free | model runs | time (s) | Lambda | RMS after (deg) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['bag']} | {r['samples']} | {r['snaps']} | {r['free']} | "
            f"{r['evaluations']} | {r['time_s']:.2f} | {r['lambda']:.4f} | {r['rms_deg']:.3f} |"
        )
    delay_rows = []
    if shipped is not None and shipped.exists():
        from amscr_ros.fit import FitOptions

        lines += [
            "",
            "The shipped recording with and without the camera delay free (why `delay_s` is "
            "a default): the measurement noise the residuals leave, and how well the snaps "
            "are timed (fold-time chi2 per snap: 1 = as one frame gap allows).",
            "",
            "| free | Lambda | delay (ms) | noise (deg) | fold-time chi2 |",
            "|---|---:|---:|---:|---:|",
        ]
        for free in (
            ("lambda", "field_offset_deg", "camera_offset_deg"),
            ("lambda", "field_offset_deg", "camera_offset_deg", "delay_s"),
        ):
            res = fit_bags([shipped], options=FitOptions(free=free, bootstrap=0))
            delay = res.estimates["delay_s"].value * 1e3 if "delay_s" in res.estimates else 0.0
            delay_rows.append(
                {
                    "free": list(free),
                    "lambda": res.estimates["lambda"].value,
                    "delay_ms": delay,
                    "sigma_deg": res.sigma_deg,
                    "snap_chi2": res.snap_chi2,
                }
            )
            lines.append(
                f"| {' '.join(free)} | {res.estimates['lambda'].value:.4f} | {delay:.1f} | "
                f"{res.sigma_deg:.3f} | {res.snap_chi2:.2f} |"
            )
    return SectionResult(lines, {"fits": rows, "delay": delay_rows})


# ---------------------------------------------------------------------- fit-identify
WITH_GAIN_X = (
    "lambda",
    "psi_tip_deg",
    "field_offset_deg",
    "camera_offset_deg",
    "delay_s",
    "gain_x",
)
"""The default free parameters and the x gain (gain_y the reference axis)."""


def section_fit_identify(options: BenchOptions) -> SectionResult:
    """Standard errors and correlations on the reference and the identification sweep."""
    from amscr_ros.fit import FitOptions, fit_runs, prepare_run
    from amscr_ros.rig.robot_config import load_robot

    robot = load_robot("linear_optimal")
    rows = []
    lines = [
        "## fit-identify: what a run identifies",
        "",
        "The optimal linear-pattern robot on the simulated rig, no errors, the true tip angle "
        "plus 0.3 deg noise as measurement (so that the table shows the runs, not the "
        "tracker); every parameter of the table free, `gain_y` the reference axis. "
        "Half-widths of the 95 % intervals, and the correlations that decide what a run can "
        "separate (|r| > 0.95: not separable from that run).",
        "",
    ]
    for experiment in ("reference_sweep", "identification"):
        run, _ = _sim(robot, experiment, seed=1, measurement="truth")
        data = prepare_run(run, metadata={})
        res = fit_runs(
            [data],
            robot,
            options=FitOptions(free=WITH_GAIN_X, bootstrap=0 if options.quick else 200),
        )
        names = res.correlated_names
        half = {n: (res.estimates[n].high - res.estimates[n].low) / 2 for n in names}
        rows.append(
            {
                "experiment": experiment,
                "samples": data.n,
                "half_width": half,
                "names": list(names),
                "correlation": np.asarray(res.correlation).tolist(),
                "lambda_rel_half_width": half["lambda"] / res.estimates["lambda"].value,
            }
        )
        lines += [
            f"### {experiment} ({data.n} samples, {len(data.snaps)} snaps)",
            "",
            "| | " + " | ".join(names) + " |",
            "|---|" + "---:|" * len(names),
            "| 95 % half-width | " + " | ".join(f"{half[n]:.3g}" for n in names) + " |",
        ]
        for i, a in enumerate(names):
            lines.append(
                f"| r({a}, .) | "
                + " | ".join(
                    ("**" if k != i and abs(res.correlation[i, k]) > 0.9 else "")
                    + f"{res.correlation[i, k]:+.2f}"
                    + ("**" if k != i and abs(res.correlation[i, k]) > 0.9 else "")
                    for k in range(len(names))
                )
                + " |"
            )
        lines.append("")
    return SectionResult(lines, rows)


# ------------------------------------------------------------------------- fit-snaps
def section_fit_snaps(options: BenchOptions) -> SectionResult:
    """The ways of handling snaps compared on runs whose truth is known."""
    from amscr_ros.fit import FitOptions, fit_runs, prepare_run, scene_with
    from amscr_ros.fit.estimate import SNAP_HANDLING
    from amscr_ros.fit.simulate import truth_of
    from amscr_ros.rig.robot_config import load_robot

    configured = load_robot("conventional")
    true_robot = configured.with_(params=configured.params.with_lambda(configured.lam * 1.03))
    lines = [
        "## fit-snaps: how snaps enter the fit",
        "",
        "The conventional robot on the short sweep, simulated with Lambda 3 % above the "
        "configured robot's, the coil frame rotated by 1.5 deg, the camera rolled by -1 deg "
        "and the true tip angle plus 0.3 deg noise as measurement; without and with a rod "
        "that relaxes to its equilibrium (scene effect `relaxation`, not in the model). "
        "Each way of handling snaps (`amscr_ros.fit.estimate.SNAP_HANDLING`; the default "
        "first) fits lambda, field_offset_deg, camera_offset_deg and delay_s from the "
        "configured robot. z = (estimate - truth) / standard error.",
        "",
        "| rod | snaps handled by | Lambda error | z | 95 % half-width | RMS fitted (deg) "
        "| RMS all steady (deg) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    rows = []
    for tau in (0.0, 0.02, 0.05):
        effects: dict[str, Any] = {
            "coils": {"calibration_mismatch": {"rotation_z_rad": math.radians(1.5)}}
        }
        if tau:
            effects["robot"] = {"relaxation": {"tau_s": tau}}
        scene = scene_with({"seed": 0}, **effects)
        run, sim_options = _sim(
            true_robot, "short_sweep", seed=0, measurement="truth", scene=scene, roll_deg=-1.0
        )
        data = prepare_run(run, metadata={})
        truth = truth_of(true_robot, scene=scene, options=sim_options).lam
        for name in SNAP_HANDLING:
            res = fit_runs(
                [data],
                configured,
                options=FitOptions(
                    free=("lambda", "field_offset_deg", "camera_offset_deg", "delay_s"),
                    snaps=name,
                    bootstrap=0,
                ),
            )
            e = res.estimates["lambda"]
            err, z, half = (
                e.value / truth - 1.0,
                (e.value - truth) / e.se,
                (e.high - e.low) / 2 / truth,
            )
            rows.append(
                {
                    "relaxation_s": tau,
                    "snaps": name,
                    "lambda_error": err,
                    "z": z,
                    "half_width": half,
                    "rms_deg": res.rms_after_deg,
                    "rms_all_deg": res.rms_all_after_deg,
                }
            )
            rod = f"relaxation {tau * 1e3:.0f} ms" if tau else "quasi-static"
            lines.append(
                f"| {rod} | {name} | {err * 100:+.2f} % | {z:+.1f} | {half * 100:.2f} % | "
                f"{res.rms_after_deg:.2f} | {res.rms_all_after_deg:.2f} |"
            )
    return SectionResult(lines, rows)


# ----------------------------------------------------------------------- fit-tracker
def section_fit_tracker(options: BenchOptions) -> SectionResult:
    """How the tracker reads a simulated rod: its error against the true tip angle."""
    from amscr_ros.rig.robot_config import load_robot

    base = load_robot("conventional")
    lines = [
        "## fit-tracker: the measurement a fit sees",
        "",
        "The conventional robot on the short sweep, ideal rig and camera, measured by the "
        "tracker from rendered frames: its error against the true tip angle, as a "
        "straight-line fit error = a + b tip (b in % of the angle; a fit reads b as a "
        "Lambda error of about twice b). The renderer draws the rod's corner-free "
        "centreline through its n segment angles.",
        "",
        "| rod | frames | error sd (deg) | a (deg) | b (% of the angle) |",
        "|---|---:|---:|---:|---:|",
    ]
    rows = []
    for n, disc in ((10, "paper"), (40, "trapezoid")):
        robot = base.with_(n=n, discretization=disc)
        run, _ = _sim(robot, "short_sweep", seed=0, measurement="tracker")
        err = np.degrees(np.asarray(run.measured) - np.asarray(run.true))
        tip = np.degrees(np.asarray(run.true))
        ok = np.isfinite(err) & (np.abs(err) < 20.0)  # the frames of a snap's swing
        design = np.column_stack([np.ones(int(ok.sum())), tip[ok]])
        a, b = np.linalg.lstsq(design, err[ok], rcond=None)[0]
        rows.append(
            {
                "n": n,
                "discretization": disc,
                "sd_deg": float(err[ok].std()),
                "a_deg": float(a),
                "b": float(b),
            }
        )
        lines.append(
            f"| n = {n} {disc} | {int(ok.sum())} | {err[ok].std():.3f} | {a:+.3f} "
            f"| {b * 100:+.3f} |"
        )
    return SectionResult(lines, rows)


# ---------------------------------------------------------------------- fit-coverage
@dataclass(frozen=True)
class CoverageErrors:
    """The known errors of the coverage study's simulated runs."""

    lambda_factor: float = 1.03
    psi_tip_offset_deg: float = -6.0
    gain_error: tuple[float, float] = (0.03, 0.01)
    rotation_deg: float = 1.5
    camera_roll_deg: float = -1.0


COVERAGE_ERRORS = CoverageErrors()
COVERAGE_FPS = 25.0
"""Camera rate of the coverage study: its frames fall on the plant's 100 Hz updates, so the
true delay is a constant 0 (at 30 fps a frame shows an update 0 to 10 ms old, a lag that
varies frame to frame and that a constant delay describes only on average)."""


def coverage_scene(seed: int) -> Any:
    """The realistic scene's noise (coils, camera) with the known field errors."""
    from amscr_ros.bench.common import BenchInputError
    from amscr_ros.config_paths import read_config_yaml
    from amscr_ros.fit import scene_with

    _, data = read_config_yaml("scenes", "realistic", what="scene", error=BenchInputError)
    effects = dict(data.get("effects") or {})
    coils = {
        k: v for k, v in dict(effects.get("coils") or {}).items() if k != "calibration_mismatch"
    }
    gx, gy = COVERAGE_ERRORS.gain_error
    coils["calibration_mismatch"] = {
        "gain_error": [gx, gy, 0.0],
        "rotation_z_rad": math.radians(COVERAGE_ERRORS.rotation_deg),
    }
    base = {"name": "realistic_noise_known_errors", "seed": seed}
    return scene_with(base, coils=coils, camera=dict(effects.get("camera") or {}))


def coverage_truth(true_robot: Any, scene: Any, sim_options: Any) -> dict[str, float]:
    """What the fit should find: Lambda with gain_y's factor, gain_x relative to y."""
    from amscr_ros.fit import truth_of

    t = truth_of(true_robot, scene=scene, options=sim_options).as_dict()
    gy = t["gain_y"]
    t["lambda"] = t["lambda"] * gy
    t["gain_x"] = t["gain_x"] / gy
    t["gain_y"] = 1.0
    return t


def coverage_runs(
    robot_name: str,
    *,
    seeds: int,
    n: int | None = None,
    discretization: str | None = None,
    experiment: str = "identification",
) -> dict[str, Any]:
    """Simulate and fit ``seeds`` runs with the known errors; count the covered intervals."""
    from amscr_ros.fit import FitOptions, fit_runs, prepare_run
    from amscr_ros.model import Pattern
    from amscr_ros.rig.robot_config import load_robot

    configured = load_robot(robot_name)
    if n is not None:
        configured = configured.with_(
            n=n, discretization=discretization or configured.discretization
        )
    pattern = configured.pattern
    if pattern.name != "uniform":
        pattern = Pattern(
            pattern.name, pattern.tip_rad + math.radians(COVERAGE_ERRORS.psi_tip_offset_deg)
        )
    true_robot = configured.with_(
        params=configured.params.with_lambda(configured.lam * COVERAGE_ERRORS.lambda_factor),
        pattern=pattern,
    )
    free = tuple(f for f in WITH_GAIN_X if f != "psi_tip_deg" or pattern.name != "uniform")
    covered: dict[str, int] = {name: 0 for name in free}
    lam_err = []
    per_run = []
    t_sim = t_fit = 0.0
    for seed in range(seeds):
        scene = coverage_scene(seed)
        t0 = time.perf_counter()
        run, sim_options = _sim(
            true_robot,
            experiment,
            seed=seed,
            measurement="tracker",
            scene=scene,
            roll_deg=COVERAGE_ERRORS.camera_roll_deg,
            fps=COVERAGE_FPS,
        )
        t_sim += time.perf_counter() - t0
        t0 = time.perf_counter()
        result = fit_runs(
            [prepare_run(run, metadata={})], configured, options=FitOptions(free=free)
        )
        t_fit += time.perf_counter() - t0
        truth = coverage_truth(true_robot, scene, sim_options)
        row: dict[str, Any] = {"seed": seed, "success": result.success}
        for name in free:
            e = result.estimates[name]
            ok = e.low <= truth[name] <= e.high
            covered[name] += int(ok)
            row[name] = {"value": e.value, "low": e.low, "high": e.high, "truth": truth[name]}
        lam_err.append(result.estimates["lambda"].value / truth["lambda"] - 1.0)
        per_run.append(row)
        missed = [
            name for name in free if not row[name]["low"] <= truth[name] <= row[name]["high"]
        ]
        print(
            f"fit-coverage: {robot_name} n={configured.n} seed {seed}: Lambda "
            f"{lam_err[-1] * 100:+.3f} %, missed: {', '.join(missed) or 'none'}",
            file=sys.stderr,
            flush=True,
        )
    return {
        "robot": robot_name,
        "n": configured.n,
        "discretization": configured.discretization,
        "seeds": seeds,
        "covered": covered,
        "lambda_rel_error": lam_err,
        "runs": per_run,
        "sim_s": t_sim / max(seeds, 1),
        "fit_s": t_fit / max(seeds, 1),
    }


def section_fit_coverage(options: BenchOptions) -> SectionResult:
    """Issue 10's targets on 20 simulated runs (3 with --quick)."""
    seeds = int(options.extra.get("fit_seeds", 3 if options.quick else 20))
    configs = [
        ("linear_optimal", 20, "trapezoid"),
        ("linear_optimal", None, None),
    ]
    studies = [coverage_runs(name, seeds=seeds, n=n, discretization=d) for name, n, d in configs]
    lines = [
        "## fit-coverage: do the intervals hold the truth?",
        "",
        f"{seeds} runs of the identification sweep (config/experiments/identification.yaml) "
        f"on the simulated rig, measured by the tracker from rendered frames "
        f"({COVERAGE_FPS:g} fps), with the "
        "realistic scene's noise (coil response, current noise, 16-bit DAC, 5 ms latency; "
        "sensor noise, defocus, uneven light, 2 % dropped frames) and known errors: Lambda "
        f"+{(COVERAGE_ERRORS.lambda_factor - 1) * 100:.0f} %, psi_tip "
        f"{COVERAGE_ERRORS.psi_tip_offset_deg:+.0f} deg, field gains "
        f"+{COVERAGE_ERRORS.gain_error[0] * 100:.0f} % (x) and "
        f"+{COVERAGE_ERRORS.gain_error[1] * 100:.0f} % (y), coil frame rotated "
        f"{COVERAGE_ERRORS.rotation_deg:+.1f} deg, camera rolled "
        f"{COVERAGE_ERRORS.camera_roll_deg:+.1f} deg. Free: "
        + ", ".join(WITH_GAIN_X)
        + " (gain_y the reference axis, so the truth of `lambda` is Lambda times the y gain "
        "and that of `gain_x` the x gain over the y gain). Each seed draws new noise.",
        "",
        "| robot (model = truth) | "
        + " | ".join(WITH_GAIN_X)
        + " | Lambda error: mean, max | sim / fit per run (s) |",
        "|---|" + "---:|" * (len(WITH_GAIN_X) + 2),
    ]
    for st in studies:
        err = np.asarray(st["lambda_rel_error"]) * 100
        cells = " | ".join(
            f"{st['covered'][n]}/{st['seeds']}" if n in st["covered"] else "-" for n in WITH_GAIN_X
        )
        lines.append(
            f"| {st['robot']}, n = {st['n']} {st['discretization']} | {cells} | "
            f"{np.mean(err):+.3f} %, {np.max(np.abs(err)):.3f} % | "
            f"{st['sim_s']:.0f} / {st['fit_s']:.1f} |"
        )
    lines += [
        "",
        "Target (issue 10): every interval holds the truth in at least 19 of 20 runs, and "
        "Lambda within 0.5 %.",
    ]
    return SectionResult(lines, studies)


__all__ = [
    "section_fit_snaps",
    "section_fit_tracker",
    "COVERAGE_ERRORS",
    "CoverageErrors",
    "coverage_runs",
    "coverage_scene",
    "coverage_truth",
    "section_fit",
    "section_fit_coverage",
    "section_fit_identify",
]
