"""Kinematic draping: the pin-jointed net ("fishnet") of Mack & Taylor and Van West et al.

A woven fabric is idealised as a net of inextensible yarns, pinned where they cross and free to
rotate there.  Draped over a mould, the net is fixed by two *generator* yarns through a start
point O; every other crossover P_{i,j} then lies on the mould at the yarn spacing d from its
two neighbours P_{i-1,j} and P_{i,j-1} (the nearer neighbours towards O):

    φ(P) = 0,   |P − P_{i∓1,j}| = d,   |P − P_{i,j∓1}| = d,

three equations for the three coordinates of P, solved by Newton from the parallelogram guess
P_{i∓1,j} + P_{i,j∓1} − P_{i∓1,j∓1}.  This is the classic net of the kinematic drapers (KinDrape,
Krogh et al. 2021; Van West, Pipes & Keefe 1990) with the simplest generators: the sections of the
mould by the planes through O that contain the initial yarn directions and the mould's normal at O
(for a symmetric mould and yarns along its planes of symmetry these are geodesics; no geodesic
is computed).  The shear angle at a crossover is γ = 90° − ∠(yarn 1, yarn 2), from the central
differences of the node positions along the two yarns.

This module knows nothing of the mechanics (no DOLFINx): it is the independent kinematic answer
that :mod:`solver.draping` is checked against.

On a surface of constant Gaussian curvature K a Tchebychev net (the net of equal yarn segments)
satisfies the sine-Gordon equation ∂²ω/∂u∂v = −K sin ω for the angle ω = 90° − γ between the yarns
(u, v the arc lengths along them, Tchebychev 1878; Hazzidakis 1879): :func:`sine_gordon_shear`
integrates it, an intrinsic check of the net that uses no embedding at all.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

Vector = np.ndarray


@dataclass(frozen=True)
class Mould:
    """A mould surface {φ = 0} with φ's gradient; φ > 0 on the side the fabric lies on.

    ``phi`` and ``grad`` take points as an array of shape (m, 3) and return (m,) and (m, 3)."""

    phi: Callable[[np.ndarray], np.ndarray]
    grad: Callable[[np.ndarray], np.ndarray]
    name: str = "mould"

    @staticmethod
    def height(f: Callable, df: Callable) -> Mould:
        """The surface z = f(x, y), with df(x, y) = (∂f/∂x, ∂f/∂y) (both on arrays):
        φ = z − f(x, y)."""

        def phi(p: np.ndarray) -> np.ndarray:
            return p[:, 2] - f(p[:, 0], p[:, 1])

        def grad(p: np.ndarray) -> np.ndarray:
            fx, fy = df(p[:, 0], p[:, 1])
            fx, fy = np.broadcast_to(fx, p[:, 0].shape), np.broadcast_to(fy, p[:, 0].shape)
            return np.stack([-fx, -fy, np.ones_like(fx)], axis=-1)

        return Mould(phi, grad, "height field")

    @staticmethod
    def sphere(radius: float, centre=(0.0, 0.0, 0.0)) -> Mould:
        """The sphere |p − c| = R, by its signed distance."""
        c = np.asarray(centre, dtype=float)

        def phi(p: np.ndarray) -> np.ndarray:
            return np.linalg.norm(p - c, axis=-1) - radius

        def grad(p: np.ndarray) -> np.ndarray:
            r = p - c
            return r / np.maximum(np.linalg.norm(r, axis=-1), 1e-300)[:, None]

        return Mould(phi, grad, "sphere")

    @staticmethod
    def cylinder(radius: float) -> Mould:
        """The cylinder y² + z² = R² (axis along x), by its signed distance."""

        def phi(p: np.ndarray) -> np.ndarray:
            return np.hypot(p[:, 1], p[:, 2]) - radius

        def grad(p: np.ndarray) -> np.ndarray:
            r = np.maximum(np.hypot(p[:, 1], p[:, 2]), 1e-300)
            return np.stack([np.zeros_like(r), p[:, 1] / r, p[:, 2] / r], axis=-1)

        return Mould(phi, grad, "cylinder")

    def normal(self, p: np.ndarray) -> np.ndarray:
        g = self.grad(p)
        return g / np.linalg.norm(g, axis=-1)[:, None]


@dataclass
class Net:
    """A draped net: crossovers ``nodes[i, j]`` (NaN where the drape stopped), the start node at
    index ``origin``, the yarn spacing ``d`` and the yarns' initial directions in the plane."""

    nodes: np.ndarray  # (n1, n2, 3)
    origin: tuple[int, int]
    d: float
    directions: np.ndarray  # (2, 2): the flat yarn directions t1, t2 (rows)

    def shear(self) -> np.ndarray:
        """γ in degrees at every crossover with four neighbours (NaN elsewhere).

        Positive when the angle between the yarns closes below 90°, as in
        :func:`solver.kinematics.shear_angle`."""
        P = self.nodes
        gamma = np.full(P.shape[:2], np.nan)
        a = P[2:, 1:-1] - P[:-2, 1:-1]  # along yarn 1
        b = P[1:-1, 2:] - P[1:-1, :-2]  # along yarn 2
        cos = np.sum(a * b, axis=-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1))
        gamma[1:-1, 1:-1] = np.degrees(np.arcsin(np.clip(cos, -1.0, 1.0)))
        return gamma

    def fibre_coordinates(self) -> tuple[np.ndarray, np.ndarray]:
        """(u, v): the arc lengths from O along yarn 1 and yarn 2 of every crossover."""
        i0, j0 = self.origin
        n1, n2 = self.nodes.shape[:2]
        return (np.arange(n1) - i0) * self.d, (np.arange(n2) - j0) * self.d

    def shear_at(self, u: float, v: float) -> float:
        """γ (degrees) at the fibre coordinates (u, v), bilinear between crossovers."""
        us, vs = self.fibre_coordinates()
        g = self.shear()
        x, y = (u - us[0]) / self.d, (v - vs[0]) / self.d
        i, j = int(math.floor(x)), int(math.floor(y))
        if not (0 <= i < len(us) - 1 and 0 <= j < len(vs) - 1):
            return math.nan
        s, t = x - i, y - j
        c = g[i : i + 2, j : j + 2]
        w = np.array([[(1 - s) * (1 - t), (1 - s) * t], [s * (1 - t), s * t]])
        return float(np.sum(w * c))


def _newton(residual, jacobian, x0: np.ndarray, *, tol: float, max_it: int = 40) -> np.ndarray:
    """Newton on m independent 3 × 3 systems at once; rows that do not converge are NaN."""
    x = np.array(x0, dtype=float)
    done = np.zeros(len(x), dtype=bool)
    for _ in range(max_it):
        r = residual(x)
        done = np.linalg.norm(r, axis=-1) < tol
        if done.all():
            break
        J = jacobian(x)
        ok = np.abs(np.linalg.det(J)) > 1e-300
        step = np.zeros_like(x)
        step[ok] = np.linalg.solve(J[ok], r[ok][..., None])[..., 0]
        x = np.where((ok & ~done)[:, None], x - step, x)
        x[~np.isfinite(x).all(axis=-1)] = np.nan
    x[~done] = np.nan
    return x


def _generator(mould: Mould, o: np.ndarray, t: np.ndarray, d: float, n: int, tol: float):
    """n nodes after O along the section of the mould by the plane through O spanned by t (unit,
    tangent) and the normal at O, each at the chord d from the last (NaN once it fails)."""
    m = np.cross(t, mould.normal(o[None])[0])  # the section plane's normal
    m /= np.linalg.norm(m)
    out = np.full((n, 3), np.nan)
    prev, last = o - d * t, o
    for k in range(n):
        step = (last - prev) / np.linalg.norm(last - prev)
        a = last

        def res(p, a=a):
            return np.stack(
                [mould.phi(p), (p - o) @ m, np.sum((p - a) ** 2, axis=-1) - d * d], axis=-1
            )

        def jac(p, a=a):
            return np.stack([mould.grad(p), np.broadcast_to(m, p.shape), 2.0 * (p - a)], axis=1)

        p = _newton(res, jac, (last + d * step)[None], tol=tol)[0]
        if np.isnan(p).any() or np.dot(p - last, step) <= 0:
            break
        out[k] = p
        prev, last = last, p
    return out


def drape(
    mould: Mould,
    *,
    start,
    d: float,
    n: int,
    theta_deg: float = 0.0,
    tol: float = 1e-12,
) -> Net:
    """Drape a square net of (2n + 1)² crossovers, spacing d, over ``mould``.

    ``start`` is a point near the mould (it is projected onto it along the normal); the yarns
    start along t1 = (cos θ, sin θ, 0) and t2 = (−sin θ, cos θ, 0), projected onto the tangent
    plane at O.  A crossover that cannot be placed (the net locks, or leaves the mould's domain)
    is NaN, and so is everything the drape would build on it.  The crossovers at the same
    distance a + b from O in all four quadrants are solved together.
    """
    o = np.asarray(start, dtype=float)[None].copy()
    for _ in range(50):  # project the start point onto the surface
        g = mould.grad(o)
        o = o - (mould.phi(o) / np.sum(g * g, axis=-1))[:, None] * g
        if abs(mould.phi(o)[0]) < tol:
            break
    o = o[0]
    th = math.radians(theta_deg)
    flat = np.array([[math.cos(th), math.sin(th)], [-math.sin(th), math.cos(th)]])
    nO = mould.normal(o[None])[0]
    P = np.full((2 * n + 1, 2 * n + 1, 3), np.nan)
    P[n, n] = o
    ks = np.arange(1, n + 1)
    for axis, row in enumerate(flat):
        t = np.array([row[0], row[1], 0.0])
        t = t - np.dot(t, nO) * nO
        t /= np.linalg.norm(t)
        for sign in (1, -1):
            nodes = _generator(mould, o, sign * t, d, n, tol)
            if axis == 0:
                P[n + sign * ks, n] = nodes
            else:
                P[n, n + sign * ks] = nodes
    signs = np.array([(1, 1), (1, -1), (-1, 1), (-1, -1)])
    for k in range(2, 2 * n + 1):  # the wavefront a + b = k, a, b >= 1
        a = np.arange(max(1, k - n), min(n, k - 1) + 1)
        b = k - a
        i = (n + signs[:, :1] * a).ravel()
        j = (n + signs[:, 1:] * b).ravel()
        si = np.repeat(signs[:, 0], len(a))
        sj = np.repeat(signs[:, 1], len(a))
        A, B, C = P[i - si, j], P[i, j - sj], P[i - si, j - sj]

        known = ~(np.isnan(A).any(-1) | np.isnan(B).any(-1) | np.isnan(C).any(-1))
        A, B, C = A[known], B[known], C[known]

        def res(p, A=A, B=B):
            return np.stack(
                [
                    mould.phi(p),
                    np.sum((p - A) ** 2, axis=-1) - d * d,
                    np.sum((p - B) ** 2, axis=-1) - d * d,
                ],
                axis=-1,
            )

        def jac(p, A=A, B=B):
            return np.stack([mould.grad(p), 2.0 * (p - A), 2.0 * (p - B)], axis=1)

        p = _newton(res, jac, A + B - C, tol=tol * max(1.0, d * d)) if len(A) else A
        # the two spheres' circle meets the mould at C too: that root is not the new crossover
        p[np.linalg.norm(p - C, axis=-1) <= 1e-6 * d] = np.nan
        P[i[known], j[known]] = p
    return Net(nodes=P, origin=(n, n), d=d, directions=flat)


def sine_gordon_shear(*, curvature: float, d: float, n: int) -> np.ndarray:
    """γ (degrees) of a Tchebychev net with orthogonal generators on a surface of constant
    Gaussian curvature K, on the quadrant u, v = 0, d, ..., n d (γ = 0 on both generators).

    ∂²ω/∂u∂v = −K sin ω with ω = π/2 − γ reads ∂²γ/∂u∂v = K cos γ; the cell-centred scheme
    γ_{i,j} = γ_{i−1,j} + γ_{i,j−1} − γ_{i−1,j−1} + d² K cos(γ̄), γ̄ the mean of the three known
    corners and the predicted fourth, is second order in d.
    """
    g = np.zeros((n + 1, n + 1))
    for i in range(1, n + 1):
        for j in range(1, n + 1):
            base = g[i - 1, j] + g[i, j - 1] - g[i - 1, j - 1]
            guess = base + d * d * curvature * math.cos(g[i - 1, j - 1])
            for _ in range(3):
                mean = 0.25 * (g[i - 1, j] + g[i, j - 1] + g[i - 1, j - 1] + guess)
                guess = base + d * d * curvature * math.cos(mean)
            g[i, j] = guess
    return np.degrees(g)
