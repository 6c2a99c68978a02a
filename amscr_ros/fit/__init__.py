"""Fit the model to recorded runs: which robot, and which rig errors, explain a run.

The reverse of replay: replay compares a run with the model as configured; a fit finds
the magneto-elastic number (M), the pattern's tip angle, the field's and the camera's
offsets (optionally per-axis field gains, a camera delay and the discretization's n)
that make the model's quasi-static response along the recorded field history match the
measured tip angles, with 95 % intervals and the correlations that say what a run can
and cannot separate (docs/fit.md).

Layers: :mod:`.data` reads a run (bags), :mod:`.forward` is the model with exact
derivatives (model), :mod:`.estimate` the least squares, :mod:`.report` the files and
plots, :mod:`.simulate` a ROS-free simulated rig run for tests and benchmarks. The fit
sits at the top of the house, beside the command line and the benchmarks.

Example
-------
>>> from amscr_ros.fit import fit_bags                          # doctest: +SKIP
>>> result = fit_bags(["bags/reference_short_sweep_conventional"])
>>> result.estimates["lambda"].value, result.rms_after_deg
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from amscr_ros.lazy import lazy_exports

if TYPE_CHECKING:  # the names below, imported on first use (``amscr --help`` stays fast)
    from amscr_ros.fit.data import (
        DataOptions,
        RobotChoice,
        RunData,
        choose_robot,
        load_run_data,
        prepare_run,
        same_robot,
    )
    from amscr_ros.fit.errors import FitError, FitInputError
    from amscr_ros.fit.estimate import (
        Estimate,
        FitOptions,
        FitResult,
        SnapComparison,
        fit_bags,
        fit_runs,
    )
    from amscr_ros.fit.parameters import DEFAULT_FREE, PARAMETERS, FitPoint, initial_point
    from amscr_ros.fit.report import (
        format_summary,
        plot_fit,
        result_json,
        rig_suggestion,
        robot_yaml_text,
        write_rig_suggestion,
        write_robot_file,
    )
    from amscr_ros.fit.simulate import SimOptions, scene_with, simulate_run, truth_of

_HOME = {
    "DataOptions": "data",
    "RobotChoice": "data",
    "RunData": "data",
    "choose_robot": "data",
    "load_run_data": "data",
    "prepare_run": "data",
    "same_robot": "data",
    "FitError": "errors",
    "FitInputError": "errors",
    "Estimate": "estimate",
    "FitOptions": "estimate",
    "FitResult": "estimate",
    "SnapComparison": "estimate",
    "fit_bags": "estimate",
    "fit_runs": "estimate",
    "DEFAULT_FREE": "parameters",
    "PARAMETERS": "parameters",
    "FitPoint": "parameters",
    "initial_point": "parameters",
    "format_summary": "report",
    "plot_fit": "report",
    "result_json": "report",
    "rig_suggestion": "report",
    "robot_yaml_text": "report",
    "write_rig_suggestion": "report",
    "write_robot_file": "report",
    "SimOptions": "simulate",
    "scene_with": "simulate",
    "simulate_run": "simulate",
    "truth_of": "simulate",
}


__all__ = [
    "DEFAULT_FREE",
    "DataOptions",
    "Estimate",
    "FitError",
    "FitInputError",
    "FitOptions",
    "FitPoint",
    "FitResult",
    "PARAMETERS",
    "RobotChoice",
    "RunData",
    "SimOptions",
    "SnapComparison",
    "choose_robot",
    "fit_bags",
    "fit_runs",
    "format_summary",
    "initial_point",
    "load_run_data",
    "plot_fit",
    "prepare_run",
    "result_json",
    "rig_suggestion",
    "robot_yaml_text",
    "same_robot",
    "scene_with",
    "simulate_run",
    "truth_of",
    "write_rig_suggestion",
    "write_robot_file",
]

__getattr__, __dir__ = lazy_exports(__name__, _HOME, globals(), __all__)
