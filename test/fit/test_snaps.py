"""Why snaps are handled as they are (amscr_ros.fit.estimate's module docstring).

The choice (:data:`amscr_ros.fit.estimate.SNAP_HANDLING`, default ``windows+fold_times``):
leave out the samples near measured and predicted snaps, fit each snap's time as one
observation, soft-L1 loss. Compared here with plain least squares over every sample
(``none``) and a robust loss over every sample (``robust``) on runs whose truth is known.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from amscr_ros.fit import FitOptions, fit_runs
from amscr_ros.fit.estimate import SNAP_HANDLING
from amscr_ros.fit.forward import predict
from amscr_ros.fit.parameters import FitPoint


def _fit(known: Any, snaps: str) -> Any:
    return fit_runs([known.data], known.configured, options=FitOptions(snaps=snaps, bootstrap=0))


def test_a_snap_predicted_a_few_frames_off_is_a_200_deg_residual(conventional_run: Any) -> None:
    """The problem: Lambda 3 % off (the configured robot) moves each fold a few frames."""
    known = conventional_run
    data = known.data
    phi, mag, _, _ = data.field_at(known.truth.delay_s)
    off = FitPoint(**{**known.truth.__dict__, "lam": known.truth.lam / 1.03})
    pred = predict(known.configured, data.t_s, phi, mag, off, jacobian=False)
    res = np.degrees(np.abs(data.measured - pred.tip))[~data.transient]
    assert res.max() > 150.0
    assert 0 < np.sum(res > 20.0) <= 5 * len(data.snaps)  # a few frames per snap


def test_plain_least_squares_is_ruled_by_the_snaps(conventional_run: Any) -> None:
    """Every sample, squared: a few samples between folds decide Lambda, wrongly."""
    known = conventional_run
    plain = _fit(known, "none")
    chosen = _fit(known, "windows+fold_times")
    truth = known.truth.lam
    assert abs(plain.estimates["lambda"].value / truth - 1.0) > 0.005
    assert abs(chosen.estimates["lambda"].value / truth - 1.0) < 0.002
    # plain least squares leaves branch mismatches of ~200 deg in its residuals
    assert plain.rms_all_after_deg > 5.0
    e = chosen.estimates["lambda"]
    assert e.low <= truth <= e.high


def test_a_robust_loss_alone_keeps_the_swings_and_loses_precision(make_run: Any) -> None:
    """A rod that swings for a few frames after a snap (relaxation 20 ms).

    The windows leave the swing out; a robust loss over every sample keeps it as outliers.
    """
    known = make_run("conventional", "short_sweep", relaxation_s=0.02)
    robust = _fit(known, "robust")
    chosen = _fit(known, "windows+fold_times")
    truth = known.truth.lam
    e = chosen.estimates["lambda"]
    assert e.low <= truth <= e.high
    assert robust.rms_after_deg > 3.0 * chosen.rms_after_deg
    assert robust.estimates["lambda"].se > 1.5 * chosen.estimates["lambda"].se


def test_fold_times_are_frame_limited_on_the_simulated_rig(linear_fit: Any) -> None:
    """The fold-time observations are as precise as one frame gap says (chi2 ~ 1)."""
    result = linear_fit
    assert len(result.snaps) == 8
    assert 0.2 < result.snap_chi2 < 3.0


def test_unknown_snap_handling_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown snap handling 'sometimes'.*windows"):
        FitOptions(snaps="sometimes")
    assert list(SNAP_HANDLING)[0] == FitOptions().snaps
