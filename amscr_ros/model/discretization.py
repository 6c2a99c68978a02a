"""Discretizations of the rod: where the angles live and how the magnetic term is weighted.

Registry :data:`DISCRETIZATIONS` (model.md):

``paper`` (default)
    n straight segments; theta_i is the angle of segment i, psi sampled at the segment
    midpoints s_i = (i - 1/2)/n, all weights 1. This is the reference analysis; it
    converges to the continuum elastica at first order in 1/n.
``trapezoid``
    theta_i is the tangent angle at the node s_i = i/n; psi sampled at the nodes; weights
    1 except w_n = 1/2 at the free end (trapezoid rule / ghost-node treatment of the
    natural boundary condition theta'(1) = 0). Second order in 1/n.

Both share the dimensionless energy
``e = 1/2 sum (theta_i - theta_{i-1})^2 - (Lambda/n^2) sum w_i cos(phi - theta_i - psi_i)``
and differ only in ``s_i``, ``w_i`` and the shape reconstruction.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from amscr_ros.model.errors import validate_choice


def _paper_nodes(n: int) -> NDArray[np.float64]:
    return (np.arange(1, n + 1) - 0.5) / n


def _paper_weights(n: int) -> NDArray[np.float64]:
    return np.ones(n)


def _paper_directions(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    # segment i points along theta_i
    return theta


def _trap_nodes(n: int) -> NDArray[np.float64]:
    return np.arange(1, n + 1) / n


def _trap_weights(n: int) -> NDArray[np.float64]:
    w = np.ones(n)
    w[-1] = 0.5
    return w


def _trap_directions(theta: NDArray[np.float64]) -> NDArray[np.float64]:
    # chord between nodes i-1 and i: mean of the two tangent angles (theta_0 = 0)
    prev = np.concatenate([np.zeros(theta.shape[:-1] + (1,)), theta[..., :-1]], axis=-1)
    return 0.5 * (prev + theta)


@dataclass(frozen=True)
class Discretization:
    """How a discretization places angles and weights (see module docstring)."""

    name: str
    order: int
    nodes: Callable[[int], NDArray[np.float64]]
    weights: Callable[[int], NDArray[np.float64]]
    chord_directions: Callable[[NDArray[np.float64]], NDArray[np.float64]]
    description: str


DISCRETIZATIONS: dict[str, Discretization] = {
    "paper": Discretization(
        "paper",
        1,
        _paper_nodes,
        _paper_weights,
        _paper_directions,
        "segment angles, psi at segment midpoints, unit weights (reference analysis)",
    ),
    "trapezoid": Discretization(
        "trapezoid",
        2,
        _trap_nodes,
        _trap_weights,
        _trap_directions,
        "node tangent angles, psi at nodes, half weight at the free end (second order)",
    ),
}


def get_discretization(name: str) -> Discretization:
    """The registered discretization ``name`` (error lists the known ones)."""
    validate_choice("discretization", name, DISCRETIZATIONS)
    return DISCRETIZATIONS[name]


def shape_points(
    theta: NDArray[np.float64], length_m: float, discretization: str = "paper"
) -> NDArray[np.float64]:
    """Centreline points from the clamp to the tip.

    Parameters
    ----------
    theta : (..., n) array
        Angles (rad) of the discretization.
    length_m : float
        Free length L (m).

    Returns
    -------
    (..., n + 1, 2) array
        Points (x, y) in m; the clamp is (0, 0), the straight robot points along +y.
    """
    theta = np.asarray(theta, dtype=np.float64)
    n = theta.shape[-1]
    ang = get_discretization(discretization).chord_directions(theta)
    step = length_m / n
    dx = -np.sin(ang) * step
    dy = np.cos(ang) * step
    pts = np.zeros(theta.shape[:-1] + (n + 1, 2))
    pts[..., 1:, 0] = np.cumsum(dx, axis=-1)
    pts[..., 1:, 1] = np.cumsum(dy, axis=-1)
    return pts


def smooth_shape_points(
    theta: NDArray[np.float64],
    length_m: float,
    discretization: str = "paper",
    *,
    samples: int = 201,
) -> NDArray[np.float64]:
    """A smooth centreline for drawing: the angle interpolated linearly along s.

    The discrete angles are knots of a continuous tangent-angle profile theta(s): for
    ``paper`` (0, 0), (s_i, theta_i) at the segment midpoints and (1, theta_n); for
    ``trapezoid`` (0, 0) and (i/n, theta_i). Integrating the tangent along it gives a
    curve with no corners whose tip tangent is exactly theta_n, which is what a camera
    sees of a real rod (the polyline of :func:`shape_points` has corners every L/n).

    Returns
    -------
    (..., samples, 2) array
        Points (m) from the clamp (0, 0) to the tip.
    """
    theta = np.asarray(theta, dtype=np.float64)
    n = theta.shape[-1]
    disc = get_discretization(discretization)
    nodes = disc.nodes(n)
    if discretization == "paper":
        knots_s = np.concatenate([[0.0], nodes, [1.0]])
        knots = np.concatenate(
            [np.zeros(theta.shape[:-1] + (1,)), theta, theta[..., -1:]], axis=-1
        )
    else:
        knots_s = np.concatenate([[0.0], nodes])
        knots = np.concatenate([np.zeros(theta.shape[:-1] + (1,)), theta], axis=-1)
    s = np.linspace(0.0, 1.0, samples)
    flat = knots.reshape(-1, knots.shape[-1])
    ang = np.stack([np.interp(s, knots_s, row) for row in flat]).reshape(
        theta.shape[:-1] + (samples,)
    )
    # exact integral of the tangent over each sub-interval with linearly varying angle
    a0, a1 = ang[..., :-1], ang[..., 1:]
    ds = length_m / (samples - 1)
    da = a1 - a0
    small = np.abs(da) < 1e-6
    safe = np.where(small, 1.0, da)
    # int (-sin a, cos a) over a linear ramp from a0 to a1, times ds
    dx = np.where(small, -np.sin(0.5 * (a0 + a1)), (np.cos(a1) - np.cos(a0)) / safe) * ds
    dy = np.where(small, np.cos(0.5 * (a0 + a1)), (np.sin(a1) - np.sin(a0)) / safe) * ds
    pts = np.zeros(theta.shape[:-1] + (samples, 2))
    pts[..., 1:, 0] = np.cumsum(dx, axis=-1)
    pts[..., 1:, 1] = np.cumsum(dy, axis=-1)
    return pts
