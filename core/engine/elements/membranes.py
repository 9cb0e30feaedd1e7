"""A membrane of constant-strain triangles whose fabric is families of tension-only fibres: the knit
as it is made, with wrinkling as the no-compression limit of its own energy.

A triangle (nodes 0, 1, 2) has a flat rest shape (the knitted pattern) with edge matrix
``Dm = [X1 - X0, X2 - X0]`` (2 x 2) and area A0. Its deformation gradient is ``F = Ds Dm^-1``,
``Ds = [x1 - x0, x2 - x0]`` (3 x 2), constant over the triangle. Each fibre family k has a unit
direction ``a_k`` in the rest plane (the wales, the courses, the two diagonals that give the knit its
shear stiffness), a law ``T_k(eps)`` (tension per unit rest width, N/m, against the engineering strain
of the fibre, :func:`core.engine.laws.fibre_law`) and a weight ``w_k``; the triangle stores

    E = A0 sum_k w_k Phi_k(|F a_k| - 1),   Phi_k(eps) = integral of T_k from -h,

Since ``F a_k = Ds Dm^-1 a_k = sum_n c_kn x_n`` with fixed coefficients ``c_k = (-(b0 + b1), b0, b1)``,
``b = Dm^-1 a_k``, a family is a bar between weighted sums of the nodes: its force on node n is
``-A0 w T c_n g / |g|`` (``g = F a_k``) and its tangent block (m, n) is
``A0 w c_m c_n (T' g g^T / |g|^2 + T / |g| (I - g g^T / |g|^2))``, exact and positive semi-definite
because ``T >= 0`` and ``T' >= 0``.

Wrinkling. Each ``Phi_k`` is convex and non-decreasing in the fibre stretch (the law is monotone and
never negative), and the stretch ``|F a_k|`` is a convex function of F, so E is convex in F: it is its
own relaxed (quasiconvex) energy, the energy of tension-field theory (Pipkin 1986, "The relaxed energy
density for isotropic elastic membranes", IMA J. Appl. Math. 36; Steigmann 1990, "Tension-field theory",
Proc. R. Soc. A 429). The stress ``sum_k T_k (F a_k)(F a_k)^T / |F a_k|`` is a sum of rank-one tensions,
never compressive: where the fabric would be compressed it wrinkles at no energy, as a knit does. The
tension's onset is smoothed over ``|eps| < h`` (``FIBRE_ONSET``) so Newton meets no kink where slack
fabric becomes taut. A wholly slack triangle (every family shorter than its rest width) has no
in-plane stiffness, as real slack fabric has none; the folds' bending, where present, still holds it.

The vectorized functions are the reference twins (reports, tests); the compiled ones are what the
relaxation (:func:`relax_forces`) and Newton's tangent (:func:`membrane_kernel`) run.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.engine.elements.common import scatter
from core.engine.jit import njit
from core.engine.laws import FibreLaws, fibre_law, fibre_values
from core.engine.network import Network
from core.types import FloatArray, FloatNx3, IntArray

__all__ = ["PAIRS", "Membranes", "bundle", "fibre_strains", "force_scale", "forces", "membrane_forces",
           "membrane_kernel", "nominal_tension", "relax_forces", "stresses"]

PAIRS = ((0, 1), (1, 2), (0, 2))
"""The node pairs of a triangle that its tangent couples."""


class Membranes(NamedTuple):
    """The compiled kernels' view of a network's membrane triangles."""

    nodes: IntArray
    """(T, 3) node rows."""
    coef: FloatArray
    """(T, K, 3) each family's coefficients c_kn: ``F a_k = sum_n c_kn x_n``."""
    area: FloatArray
    """(T,) rest area A0, m^2."""
    table: IntArray
    """(T, K) each family's law table, -1 for none."""
    weight: FloatArray
    """(T, K) each family's weight w_k (dimensionless)."""
    strain: FloatArray
    force: FloatArray
    energy: FloatArray
    npts: IntArray
    onset: FloatArray


_EMPTY_TABLES = (np.zeros((1, 2)), np.array([[0.0, 1.0]]), np.zeros((1, 2)), np.full(1, 2, np.int64), np.zeros(1))


def bundle(net: Network) -> Membranes:
    laws = net.membrane_laws
    tables = _EMPTY_TABLES if laws is None else (laws.strain, laws.force, laws.energy, laws.npts, laws.onset)
    return Membranes(net.membranes, net.membrane_coef, net.membrane_area, net.membrane_table, net.membrane_weight,
                     *tables)


def _fibres(x: FloatNx3, data: Membranes) -> tuple[FloatArray, FloatArray]:
    """(g (T, K, 3), |g| (T, K)): each family's deformed direction ``F a_k`` and stretch."""
    g = np.einsum("tkn,tnc->tkc", data.coef, x[data.nodes])
    return g, np.sqrt(np.einsum("tkc,tkc->tk", g, g))


def fibre_strains(x: FloatNx3, data: Membranes) -> FloatArray:
    """(T, K) each family's engineering strain ``|F a_k| - 1``."""
    return _fibres(x, data)[1] - 1.0


def _laws(data: Membranes, eps: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    laws = FibreLaws(data.strain, data.force, data.energy, data.npts, data.onset)
    t, k, e = fibre_values(laws, data.table.reshape(-1), eps.reshape(-1))
    return t.reshape(eps.shape), k.reshape(eps.shape), e.reshape(eps.shape)


def membrane_forces(x: FloatNx3, data: Membranes) -> tuple[FloatNx3, float]:
    """(nodal forces N, energy J) of the triangles at ``x``: the forces are ``-grad E``."""
    out = np.zeros_like(x)
    if not len(data.nodes):
        return out, 0.0
    g, lam = _fibres(x, data)
    t, _, e = _laws(data, lam - 1.0)
    w = np.where(data.table >= 0, data.weight, 0.0) * data.area[:, None]
    q = w * t / np.where(lam > 0, lam, 1.0)  # (T, K)
    per = np.einsum("tk,tkn,tkc->tnc", q, data.coef, g)  # dE/dx_n
    for n in range(3):
        for axis in range(3):
            out[:, axis] -= np.bincount(data.nodes[:, n], weights=per[:, n, axis], minlength=len(x))
    return out, float(np.sum(w * e))


def force_scale(x: FloatNx3, data: Membranes) -> float:
    """The largest nodal force of one family (N): the relative residual's scale beside the members'."""
    if not len(data.nodes):
        return 0.0
    g, lam = _fibres(x, data)
    t, _, _ = _laws(data, lam - 1.0)
    w = np.where(data.table >= 0, data.weight, 0.0) * data.area[:, None]
    return float(np.max(np.abs(w * t)[:, :, None] * np.abs(data.coef), initial=0.0))


def forces(x: FloatNx3, data: Membranes) -> tuple[FloatNx3, float]:
    """The reference twin's (nodal forces N, energy J)."""
    return membrane_forces(x, data)


def stresses(x: FloatNx3, data: Membranes) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(principal tensions (T, 2) N/m, largest first; the first's direction (T, 3); family tensions
    (T, K) N/m) of each triangle: the tension per unit rest width ``sum_k w_k T_k u_k u_k^T``, u_k the
    family's deformed direction, the measure of the knit's tests and strengths (per unstretched width,
    finite however far a wrinkled triangle is crushed). Never compressive (see the module)."""
    if not len(data.nodes):
        return np.zeros((0, 2)), np.zeros((0, 3)), np.zeros((0, data.table.shape[1]))
    sigma, t = nominal_tension(x, data)
    vals, vecs = np.linalg.eigh(sigma)  # ascending; the two largest are the in-plane ones
    return np.c_[vals[:, 2], vals[:, 1]], vecs[:, :, 2], t


def nominal_tension(x: FloatNx3, data: Membranes) -> tuple[FloatArray, FloatArray]:
    """((T, 3, 3) each triangle's tension tensor per unit rest width, N/m; (T, K) its families' tensions)."""
    g, lam = _fibres(x, data)
    t, _, _ = _laws(data, lam - 1.0)
    w = np.where(data.table >= 0, data.weight, 0.0)
    inv2 = 1.0 / np.where(lam > 0, lam * lam, 1.0)
    return np.einsum("tk,tkc,tkd->tcd", w * t * inv2, g, g), t


@njit(nogil=True, inline="always", error_model="numpy")
def _family(x, data, q, k):  # pragma: no cover - compiled
    """(g0, g1, g2, |g|, T, T', Phi) of family k of triangle q."""
    c = data.coef
    a = data.nodes[q, 0]
    b = data.nodes[q, 1]
    d = data.nodes[q, 2]
    g0 = c[q, k, 0] * x[a, 0] + c[q, k, 1] * x[b, 0] + c[q, k, 2] * x[d, 0]
    g1 = c[q, k, 0] * x[a, 1] + c[q, k, 1] * x[b, 1] + c[q, k, 2] * x[d, 1]
    g2 = c[q, k, 0] * x[a, 2] + c[q, k, 1] * x[b, 2] + c[q, k, 2] * x[d, 2]
    lam = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
    t, dt, e = fibre_law(data.table[q, k], lam - 1.0, data.strain, data.force, data.energy, data.npts, data.onset)
    return g0, g1, g2, lam, t, dt, e


@njit(nogil=True, inline="always", error_model="numpy")
def relax_forces(x, data, r, s, slack_start):  # noqa: C901, PLR0915 - a compiled kernel, one loop  # pragma: no cover
    """The triangles' forces into ``r`` and their stiffness bounds into ``s`` for the relaxation;
    returns the largest nodal force of a family (N), for the relative residual's scale. The bound of a
    family's 3 x 3 core ``alpha u u^T + beta (I - u u^T)`` (u = g / |g|) on row p is
    ``beta + |alpha - beta| |u_p| |u|_1``, times ``A0 w |c_m| |c|_1`` on node m; ``alpha`` is at least the
    law's first slope, so slack fabric moves no faster than taut (``slack_start``: on every axis). A
    triangle's corners are read once and its forces and bounds summed locally, then written once."""
    fmax = 0.0
    fr = np.zeros((3, 3))
    fs = np.zeros((3, 3))
    for q in range(data.nodes.shape[0]):
        n0 = data.nodes[q, 0]
        n1 = data.nodes[q, 1]
        n2 = data.nodes[q, 2]
        # edge vectors: F a_k = b0 (x1 - x0) + b1 (x2 - x0), b = (c_k1, c_k2)
        e10 = x[n1, 0] - x[n0, 0]
        e11 = x[n1, 1] - x[n0, 1]
        e12 = x[n1, 2] - x[n0, 2]
        e20 = x[n2, 0] - x[n0, 0]
        e21 = x[n2, 1] - x[n0, 1]
        e22 = x[n2, 2] - x[n0, 2]
        for a in range(3):
            for p in range(3):
                fr[a, p] = 0.0
                fs[a, p] = 0.0
        for k in range(data.table.shape[1]):
            tab = data.table[q, k]
            if tab < 0:
                continue
            w = data.area[q] * data.weight[q, k]
            if w == 0.0:
                continue
            b0 = data.coef[q, k, 1]
            b1 = data.coef[q, k, 2]
            g0 = b0 * e10 + b1 * e20
            g1 = b0 * e11 + b1 * e21
            g2 = b0 * e12 + b1 * e22
            lam = np.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
            t, dt, _ = fibre_law(tab, lam - 1.0, data.strain, data.force, data.energy, data.npts, data.onset)
            s0 = (data.force[tab, 1] - data.force[tab, 0]) / (data.strain[tab, 1] - data.strain[tab, 0])
            alpha = dt if dt > s0 else s0
            if lam > 0.0:
                inv = 1.0 / lam
                beta = t * inv
                u0 = abs(g0) * inv
                u1 = abs(g1) * inv
                u2 = abs(g2) * inv
            else:
                beta = 0.0
                u0 = u1 = u2 = 1.0
            c0 = -(b0 + b1)
            csum = abs(c0) + abs(b0) + abs(b1)
            if slack_start and t <= 0.0:
                bb0 = bb1 = bb2 = alpha * 1.7320508075688772
            else:
                diff = abs(alpha - beta) * (u0 + u1 + u2)
                bb0 = beta + diff * u0
                bb1 = beta + diff * u1
                bb2 = beta + diff * u2
            pull = w * beta  # dE/dg = w T g / |g|
            wc = w * csum
            for n in range(3):
                cn = c0 if n == 0 else (b0 if n == 1 else b1)
                m = wc * abs(cn)
                fs[n, 0] += m * bb0
                fs[n, 1] += m * bb1
                fs[n, 2] += m * bb2
                pc = pull * cn
                fr[n, 0] -= pc * g0
                fr[n, 1] -= pc * g1
                fr[n, 2] -= pc * g2
                f = abs(w * t * cn)
                if f > fmax:
                    fmax = f
        for n in range(3):
            node = data.nodes[q, n]
            for p in range(3):
                r[node, p] += fr[n, p]
                s[node, p] += fs[n, p]
    return fmax


@njit(nogil=True, error_model="numpy")
def membrane_kernel(x, data, pos, r, tangent, with_tangent):  # noqa: C901 - a compiled kernel, one loop  # pragma: no cover
    """The triangles' forces into ``r`` and (``with_tangent``) their exact tangent into ``tangent``;
    returns their energy."""
    energy = 0.0
    block = np.zeros((9, 9))
    u = np.empty(3)
    for q in range(data.nodes.shape[0]):
        if with_tangent:
            for i in range(9):
                for j in range(9):
                    block[i, j] = 0.0
        used = False
        for k in range(data.table.shape[1]):
            if data.table[q, k] < 0:
                continue
            w = data.area[q] * data.weight[q, k]
            if w == 0.0:
                continue
            g0, g1, g2, lam, t, dt, e = _family(x, data, q, k)
            energy += w * e
            if lam <= 0.0:
                continue
            beta = t / lam
            for n in range(3):
                node = data.nodes[q, n]
                cn = data.coef[q, k, n]
                r[node, 0] -= w * beta * cn * g0
                r[node, 1] -= w * beta * cn * g1
                r[node, 2] -= w * beta * cn * g2
            if not with_tangent or (t == 0.0 and dt == 0.0):
                continue
            used = True
            u[0] = g0 / lam
            u[1] = g1 / lam
            u[2] = g2 / lam
            for p in range(3):
                for c in range(3):
                    core = (dt - beta) * u[p] * u[c] + (beta if p == c else 0.0)
                    for m in range(3):
                        cm = data.coef[q, k, m] * w * core
                        for n in range(3):
                            block[3 * m + p, 3 * n + c] += cm * data.coef[q, k, n]
        if used:
            scatter(tangent, pos, q, block)
    return energy
