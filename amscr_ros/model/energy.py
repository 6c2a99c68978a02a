"""Energy, gradient and tridiagonal Hessian of the discrete rod: pure, batched kernels.

All kernels take ``theta`` of shape (B, n) (a batch of states), the phase
``alpha = phi - psi`` of shape (B, n) or (n,), and the magnetic weights
``mu = Lambda w / n^2`` of shape (B, n) or (n,), and work in the dimensionless form of
model.md::

    e(theta) = 1/2 sum_i (theta_i - theta_{i-1})^2 - sum_i mu_i cos(alpha_i - theta_i)

with theta_0 = 0 (the clamp). The Hessian is ``K + diag(mu cos(alpha - theta))`` with
K = tridiag(-1, 2, -1) except K_nn = 1, so its off-diagonal is the constant -1 and only
the diagonal is returned.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def stiffness_diagonal(n: int) -> Array:
    """(n,) diagonal of the stiffness matrix K: 2, ..., 2, 1 (K = [1] for n = 1)."""
    k = np.full(n, 2.0)
    k[-1] = 1.0
    return k


def differences(theta: Array) -> Array:
    """(B, n) theta_i - theta_{i-1} with theta_0 = 0."""
    d = np.empty_like(theta)
    d[..., 0] = theta[..., 0]
    np.subtract(theta[..., 1:], theta[..., :-1], out=d[..., 1:])
    return d


def elastic_energy(theta: Array) -> Array:
    """(B,) 1/2 sum (theta_i - theta_{i-1})^2."""
    d = differences(theta)
    return 0.5 * np.einsum("...i,...i->...", d, d)


def magnetic_energy(theta: Array, alpha: Array, mu: Array) -> Array:
    """(B,) -sum mu_i cos(alpha_i - theta_i)."""
    return -np.sum(mu * np.cos(alpha - theta), axis=-1)


def total_energy(theta: Array, alpha: Array, mu: Array) -> Array:
    """(B,) elastic + magnetic energy (dimensionless)."""
    return elastic_energy(theta) + magnetic_energy(theta, alpha, mu)


def stiffness_product(theta: Array) -> Array:
    """(B, n) K theta."""
    d = differences(theta)
    kt = d.copy()
    kt[..., :-1] -= d[..., 1:]
    return kt


def gradient(theta: Array, alpha: Array, mu: Array) -> Array:
    """(B, n) de/dtheta = K theta - mu sin(alpha - theta)."""
    return stiffness_product(theta) - mu * np.sin(alpha - theta)


def gradient_and_hessian(theta: Array, alpha: Array, mu: Array) -> tuple[Array, Array]:
    """Gradient (B, n) and Hessian diagonal (B, n); the off-diagonal is -1."""
    c = alpha - theta
    s = np.sin(c)
    co = np.cos(c)
    g = stiffness_product(theta) - mu * s
    h = stiffness_diagonal(theta.shape[-1]) + mu * co
    return g, h


def hessian_diagonal(theta: Array, alpha: Array, mu: Array) -> Array:
    """(B, n) diagonal of the Hessian K + diag(mu cos(alpha - theta))."""
    return stiffness_diagonal(theta.shape[-1]) + mu * np.cos(alpha - theta)


def phase_derivative(theta: Array, alpha: Array, mu: Array) -> Array:
    """(B, n) d(gradient)/d(phi) = -mu cos(alpha - theta)."""
    return -mu * np.cos(alpha - theta)


def third_derivative_along(theta: Array, alpha: Array, mu: Array, v: Array) -> Array:
    """(B,) d^3 e / dx^3 along direction v at theta: sum mu_i sin(alpha_i - theta_i) v_i^3."""
    return np.sum(mu * np.sin(alpha - theta) * v**3, axis=-1)


def dense_hessian(theta: Array, alpha: Array, mu: Array) -> Array:
    """(B, n, n) dense Hessian (for tests and small eigen-problems)."""
    h = hessian_diagonal(theta, alpha, mu)
    n = h.shape[-1]
    out = np.zeros(h.shape + (n,))
    idx = np.arange(n)
    out[..., idx, idx] = h
    out[..., idx[:-1], idx[1:]] = -1.0
    out[..., idx[1:], idx[:-1]] = -1.0
    return out
