"""
Eigen-solutions of diagonal-plus-rank-one matrices D + rho z z^T, compiled.

The coupled eigenproblem of a component on one DOF is such a matrix
(`coupled.CoupledSystem.solve`). Its eigenvalues are the roots of the secular equation

    f(lambda) = 1 + rho sum_i z_i^2 / (d_i - lambda) = 0,

one in each interval (d_k, d_k+1) and the last in (d_max, d_max + rho |z|^2), and its
eigenvectors are (D - lambda)^-1 z, normalised. That costs O(n^2) per matrix against a
dense solver's O(n^3), and needs only the three projections of each eigenvector that the
coupled method uses.

Accuracy follows LAPACK's dlaed4 and dlaed3: each root is found as tau = lambda - d_o from
its nearest pole d_o, so every difference d_i - lambda is formed without cancellation, by
the rational two-pole iteration of dlaed4 safeguarded by bisection; the eigenvectors are
then built from the z that the computed roots solve exactly (the Gu-Eisenstat form of the
Loewner theorem), so they are orthogonal to working precision. A matrix whose z has a
negligible entry or whose d has (nearly) repeated entries needs deflation, which this
solver does not do: it reports such matrices, and the caller solves them densely.
"""

from __future__ import annotations

import numpy as np

from randvib_ros.core.compiled import kernel

MAX_ITERATIONS = 40
"""Iterations per root before a matrix is handed back to the dense solver [-]."""

_EPS = float(np.finfo(float).eps)


@kernel
def _root(d, z2, rho, k):
    """Root k of the secular equation as (origin index, tau), or (-1, 0.0) if unconverged."""
    n = len(d)
    last = k == n - 1
    if last:
        origin = k                                      # the root is below d_k + rho |z|^2
        lo, hi = 0.0, 2.0 * rho * z2.sum()
    else:
        gap = d[k + 1] - d[k]
        mid = 0.5 * gap
        f_mid = 1.0
        for i in range(n):
            f_mid += rho * z2[i] / ((d[i] - d[k]) - mid)
        if f_mid >= 0.0:
            origin, lo, hi = k, 0.0, mid
        else:
            origin, lo, hi = k + 1, -mid, 0.0
    base = d[origin]
    tau = 0.5 * (lo + hi)
    for _ in range(MAX_ITERATIONS):
        # f and its derivative split into the poles left (psi) and right (phi) of the root
        psi = dpsi = phi = dphi = 0.0
        for i in range(n):
            delta = (d[i] - base) - tau
            term = rho * z2[i] / delta
            if i <= k:
                psi += term
                dpsi += term / delta
            else:
                phi += term
                dphi += term / delta
        w = 1.0 + psi + phi
        if abs(w) <= 8.0 * n * _EPS * (1.0 + abs(psi) + abs(phi)):
            return origin, tau
        if w < 0.0:
            lo = tau
        else:
            hi = tau
        left = (d[k] - base) - tau
        if last:
            eta = left * w / (w - left * (dpsi + dphi))
        else:
            right = (d[k + 1] - base) - tau
            a = (left + right) * w - left * right * (dpsi + dphi)
            b = left * right * w
            c = w - left * dpsi - right * dphi
            # c eta^2 - a eta + b = 0: of its two roots (each formed without cancellation),
            # the one between the poles, left < eta < right
            q = a + np.copysign(np.sqrt(abs(a * a - 4.0 * b * c)), a)
            eta = 2.0 * b / q if q != 0.0 else 0.0
            if not left < eta < right and c != 0.0:
                eta = q / (2.0 * c)
        if w * eta >= 0.0:                       # a step away from the root: take Newton's
            eta = -w / (dpsi + dphi)
        step = tau + eta
        if not lo < step < hi:
            step = 0.5 * (lo + hi)
        if step == tau:
            return origin, tau
        tau = step
    return -1, 0.0


@kernel
def solve_one(d, z, rho, projections, values, out, delta):
    """
    One matrix D + rho z z^T: eigenvalues into `values`, projections into `out`.

    `out[r, k]` = projections[r]^T v_k; `z` is overwritten, `delta` (n, n) is scratch.
    Returns False, leaving the outputs undefined, when the matrix needs deflation or a root
    did not converge.
    """
    n = len(d)
    z2 = z * z
    scale = max(d[n - 1], rho * z2.sum())
    for i in range(n):
        if rho * z2[i] <= 8.0 * _EPS * scale:
            return False
        if i and d[i] - d[i - 1] <= 8.0 * _EPS * scale:
            return False
    for k in range(n):
        origin, tau = _root(d, z2, rho, k)
        if origin < 0:
            return False
        values[k] = d[origin] + tau
        for i in range(n):
            delta[k, i] = (d[i] - d[origin]) - tau          # d_i - lambda_k, no cancellation
    for i in range(n):
        # z_hat_i^2 = prod_k (lambda_k - d_i) / prod_{k != i} (d_k - d_i) / rho
        prod = -delta[n - 1, i] / rho
        for k in range(i):
            prod *= delta[k, i] / (d[k] - d[i])
        for k in range(i, n - 1):
            prod *= delta[k, i] / (d[k + 1] - d[i])
        z_hat = np.sqrt(abs(prod))
        z[i] = z_hat if z[i] >= 0.0 else -z_hat
    for k in range(n):
        norm2 = 0.0
        for i in range(n):
            delta[k, i] = z[i] / delta[k, i]                 # unnormalised eigenvector
            norm2 += delta[k, i] * delta[k, i]
        inv = 1.0 / np.sqrt(norm2)
        for p in range(projections.shape[0]):
            total = 0.0
            for i in range(n):
                total += projections[p, i] * delta[k, i]
            out[p, k] = total * inv
    return True
