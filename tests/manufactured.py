"""Manufactured solutions in the periodic channel, with sources derived symbolically.

The velocity comes from a stream function (so it is divergence-free) periodic in x;
the source is f = Re (du/dt + u . grad u) - div(grad u + grad u^T) + grad p.
"""
from __future__ import annotations

import numpy as np
import sympy as sp

X, Y, T = sp.symbols("x y t", real=True)


class Manufactured:
    def __init__(self, psi, p, Re: float):
        u = sp.diff(psi, Y)
        v = -sp.diff(psi, X)
        vel = [u, v]
        grads = [[sp.diff(c, X), sp.diff(c, Y)] for c in vel]
        f = []
        for i, c in enumerate(vel):
            visc = sum(sp.diff(grads[i][j] + grads[j][i], (X, Y)[j]) for j in range(2))
            conv = vel[0] * grads[i][0] + vel[1] * grads[i][1]
            f.append(Re * (sp.diff(c, T) + conv) - visc + sp.diff(p, (X, Y)[i]))
        lam = lambda e: sp.lambdify((X, Y, T), sp.simplify(e), "numpy")
        self._vel = [lam(c) for c in vel]
        self._grad = [[lam(g) for g in row] for row in grads]
        self._f = [lam(c) for c in f]
        self._p = lam(p)

    @staticmethod
    def _b(val, x):
        return np.broadcast_to(np.asarray(val, float), np.shape(x))

    def velocity(self, x, y, t=0.0):
        return np.stack([self._b(c(x, y, t), x) for c in self._vel], axis=-1)

    def grad(self, x, y, t=0.0):
        return np.stack([np.stack([self._b(g(x, y, t), x) for g in row], -1)
                         for row in self._grad], axis=-2)

    def force(self, x, y, t=0.0):
        return np.stack([self._b(c(x, y, t), x) for c in self._f], axis=-1)

    def pressure(self, x, y, t=0.0):
        return self._b(self._p(x, y, t), x)


def steady_solution(L: float, Re: float) -> Manufactured:
    k = 2 * sp.pi / L
    psi = sp.Rational(1, 2) * sp.sin(k * X) * sp.cos(sp.pi * Y) + Y ** 2 / 2
    p = sp.cos(k * X) * sp.sin(sp.pi * Y)
    return Manufactured(psi, p, Re)


def unsteady_polynomial(Re: float) -> Manufactured:
    """u = (a(t) y^2, b(t)), p = c(t) y: exact in the P2/P1 spaces, so the only
    error left is the time discretization (convection is nonzero: b * 2 a y)."""
    a, b, c = sp.sin(T) + 1, sp.cos(2 * T) / 2, sp.cos(T)
    psi = a * Y ** 3 / 3 - b * X
    # -b X is not periodic, but only its derivatives enter: v = b is
    return Manufactured(psi, c * Y, Re)
