"""Shared data for the bag tests: tolerances, and a synthetic run with known hysteresis.

The toy robot (:func:`toy_tip_deg`) has three branches of tip angle against field direction
phi (deg): A: 0.8 phi; B: 0.8 phi - 190 (entered from A when phi > 150, left for A when
phi < 100); C: 0.8 phi + 190 (entered from A when phi < -150, left for A when phi > -100).
The sweep ramps the field up at phi = 0, then goes 0 -> 180 -> -180 -> 0 deg in 1 deg
steps, so it snaps four times and its extremes are +120 deg (phi = 150) and -120 deg
(phi = -150). The recorded truth is the toy, the measurement the toy + 1 deg, the
recorded prediction the toy - 0.5 deg.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from amscr_ros.bags import BagWriter
from amscr_ros.bags import topics as T
from amscr_ros.bags import types as M


@dataclass(frozen=True)
class Tolerances:
    """Every tolerance of test/bags in one place."""

    angle_deg: float = 1e-9  # table entries and errors of the exact synthetic run
    rms_deg: float = 1e-9


TOL = Tolerances()

FULL_FIELD = 30e3  # A/m
STEP_NS = 100_000_000  # one field step every 100 ms
T0_NS = 1_700_000_000_000_000_000
MEAS_OFFSET_DEG = 1.0
PRED_OFFSET_DEG = -0.5
LATENCY_NS = 5_000_000  # log time = stamp + 5 ms


@pytest.fixture
def tol() -> Tolerances:
    return TOL


def toy_tip_deg(phi_deg: np.ndarray) -> np.ndarray:
    """Tip angle (deg) of the toy robot following a history of field directions (deg)."""
    branch = "A"
    out = np.empty(len(phi_deg))
    offsets = {"A": 0.0, "B": -190.0, "C": 190.0}
    for k, phi in enumerate(phi_deg):
        if branch == "A" and phi > 150:
            branch = "B"
        elif branch == "A" and phi < -150:
            branch = "C"
        elif branch == "B" and phi < 100:
            branch = "A"
        elif branch == "C" and phi > -100:
            branch = "A"
        out[k] = 0.8 * phi + offsets[branch]
    return out


def toy_predict(magnitude: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The toy as a ``predict`` callable of :func:`amscr_ros.bags.replay.compare` (SI)."""
    assert magnitude.shape == direction.shape
    return np.radians(toy_tip_deg(np.degrees(direction)))


def sweep_deg() -> tuple[np.ndarray, np.ndarray]:
    """(magnitude A/m, direction deg) of every field step of the synthetic run."""
    ramp_mag = np.linspace(0.0, FULL_FIELD, 11)
    ramp_dir = np.zeros(11)
    path = np.concatenate([np.arange(1, 181), np.arange(179, -181, -1), np.arange(-179, 1)])
    magnitude = np.concatenate([ramp_mag, np.full(path.size, FULL_FIELD)])
    direction = np.concatenate([ramp_dir, path.astype(float)])
    return magnitude, direction


def write_synthetic_run(path: Path, *, with_truth: bool = True) -> Path:
    """Write the synthetic run (see the module docstring) to a new bag folder."""
    magnitude, direction = sweep_deg()
    tip = toy_tip_deg(direction)
    topics = [spec for spec in T.DEFAULT_TOPICS if with_truth or spec.name != T.TRUE_POSTURE]
    with BagWriter(path, topics=topics) as bag:

        def put(topic: str, stamp: int, msg: object) -> None:
            bag.write(topic, stamp + LATENCY_NS, msg)

        put(T.EXPERIMENT_EVENTS, T0_NS, M.make_experiment_event(T0_NS, 0, "toy", "start"))
        for k, (mag, phi_deg, tip_deg) in enumerate(zip(magnitude, direction, tip, strict=True)):
            t = T0_NS + k * STEP_NS
            phi = np.radians(phi_deg)
            put(T.FIELD_REQUEST, t, M.make_field_request(t, mag, phi))
            put(T.FIELD_APPLIED, t + 1_000_000, M.make_field_state(t + 1_000_000, mag, phi))
            field = {"field_magnitude": mag, "field_direction": phi}  # what they answer
            if with_truth:
                put(
                    T.TRUE_POSTURE,
                    t + 2_000_000,
                    M.make_posture(t + 2_000_000, [np.radians(tip_deg)], **field),
                )
            put(
                T.PREDICTED_POSTURE,
                t + 3_000_000,
                M.make_posture(t + 3_000_000, [np.radians(tip_deg + PRED_OFFSET_DEG)], **field),
            )
            put(
                T.TRACKER_TIP,
                t + 20_000_000,
                M.make_tip_measurement(t + 20_000_000, np.radians(tip_deg + MEAS_OFFSET_DEG)),
            )
            if k % 7 == 3:  # a frame the tracker could not use: must be ignored
                put(
                    T.TRACKER_TIP,
                    t + 60_000_000,
                    M.make_tip_measurement(t + 60_000_000, 3.0, valid=False, reason="glare"),
                )
        t_end = T0_NS + len(magnitude) * STEP_NS
        put(T.EXPERIMENT_EVENTS, t_end, M.make_experiment_event(t_end, 2, "toy", "end"))
    return path


@pytest.fixture(scope="session")
def synthetic_run_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_run(tmp_path_factory.mktemp("replay") / "toy_run")


@pytest.fixture(scope="session")
def synthetic_run_bag_no_truth(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_run(
        tmp_path_factory.mktemp("replay") / "toy_run_real_rig", with_truth=False
    )


@pytest.fixture
def toy() -> SimpleNamespace:
    """The toy model and run writer, for tests (test modules cannot import conftest)."""
    return SimpleNamespace(
        tip_deg=toy_tip_deg,
        predict=toy_predict,
        sweep_deg=sweep_deg,
        write=write_synthetic_run,
        meas_offset_deg=MEAS_OFFSET_DEG,
        pred_offset_deg=PRED_OFFSET_DEG,
        t0_ns=T0_NS,
        step_ns=STEP_NS,
    )
