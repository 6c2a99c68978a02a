"""DriverLink: the simulated rig's field from the driver's measured currents, while fresh."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amscr_ros.rig import DriverLink, RigInputError, load_rig_config

K = load_rig_config().calibration.matrix


def link(timeout_s: float = 0.5) -> DriverLink:
    return DriverLink(K, current_limit_a=20.0, overcurrent_margin_a=0.2, timeout_s=timeout_s)


def test_field_is_k_true_times_the_measured_currents_while_fresh() -> None:
    ln = link()
    st = ln.state(0.0)
    assert not st.present and not st.gone and st.age_s is None and not np.any(st.field_a_per_m)
    assert ln.receive([1.0, -2.0, 3.0], 1.0) is None
    st = ln.state(1.3)
    assert st.present and not st.gone and st.age_s == pytest.approx(0.3)
    np.testing.assert_allclose(st.field_a_per_m, K @ [1.0, -2.0, 3.0])


def test_stale_currents_are_the_driver_gone_and_the_field_zero() -> None:
    ln = link(timeout_s=0.5)
    ln.receive([12.0, 0.0, 0.0], 2.0)
    assert ln.state(2.5).present  # at the limit: still fresh
    st = ln.state(2.51)
    assert st.gone and not st.present and not np.any(st.field_a_per_m)
    assert ln.receive([6.0, 0.0, 0.0], 3.0) is None  # the driver is back: not latched
    np.testing.assert_allclose(ln.state(3.0).field_a_per_m, K @ [6.0, 0.0, 0.0])


@pytest.mark.parametrize(
    ("currents", "why"),
    [
        ([1e300, 0.0, 0.0], "beyond what the driver lets flow"),  # issue 8: once stopped rig_sim
        ([0.0, -20.21, 0.0], "beyond what the driver lets flow"),
        ([math.nan, 0.0, 0.0], "not 3 finite numbers"),
        ([math.inf, 0.0, 0.0], "not 3 finite numbers"),
        ([1.0, 2.0], "not 3 finite numbers"),
        ("abc", "not"),
    ],
)
def test_currents_no_driver_could_measure_are_refused(currents, why: str) -> None:
    ln = link()
    ln.receive([3.0, 0.0, 0.0], 0.0)
    assert why in ln.receive(currents, 0.1)
    st = ln.state(0.2)  # the previous field stays, and the refused message is no sign of life
    np.testing.assert_allclose(st.field_a_per_m, K @ [3.0, 0.0, 0.0])
    assert ln.refused == 1 and ln.accepted == 1
    assert ln.state(0.51).gone
    assert ln.receive([0.0, 20.2, 0.0], 0.6) is None  # noise within the margin is a current


def test_invalid_construction() -> None:
    with pytest.raises(RigInputError, match="timeout_s must be in"):
        link(timeout_s=0.0)
    with pytest.raises(RigInputError, match="t must be a finite number"):
        link().state(math.nan)
