"""Members: struts and cables along a line between two nodes, linear (``T = EA eps``) or with a
non-linear law (:mod:`core.engine.laws`); a cable (or knit edge) is tension-only and carries nothing
while shorter than its rest length.

Member k of ``x_i -> x_j`` pulls its ends together with ``T`` along ``b = (x_j - x_i) / L``; its
tangent block is ``(k_t - T/L) b b^T + (T/L) I`` (``k_t = dT/dL``, EA/L0 for a linear member), entered
as +blk at (i, i) and (j, j) and -blk at (i, j) and (j, i). In the relaxation each end gets the
Gershgorin row sums of ``|(k_t - T/L) b b^T + (T/L) I|`` per axis as its stiffness bound (with |T|,
so a compressed strut raises the mass rather than lowering it).

Members are the one element inlined into the relaxation's loop and with a tangent layout of their
own (4 x 3 x 3 positions a member): they are most of every network and its hot path.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.engine.jit import njit
from core.engine.laws import law_arrays, law_forces, law_segment
from core.engine.network import Network
from core.types import FloatArray, FloatM, FloatNx3, IntArray

__all__ = ["Members", "bundle", "fill_kernel", "law_force", "law_state", "member_state", "relax_forces",
           "state_kernel"]


class Members(NamedTuple):
    """The compiled kernels' view of a network's members; with no laws the law arrays are empty
    (every member linear: the kernels then run the linear spring inline)."""

    ei: IntArray
    ej: IntArray
    rest: FloatArray
    ea: FloatArray
    cable: np.ndarray
    term: IntArray
    """(M, 2) the law table of each member's two terms, -1 for none (empty: every member linear)."""
    scale: FloatArray
    strain: FloatArray
    force: FloatArray
    energy: FloatArray
    npts: IntArray


def bundle(net: Network, *, by_nodes: bool = False) -> Members:
    """The members as the kernels read them; ``by_nodes``: sorted by their end nodes, so that the
    relaxation walks the node arrays nearly in order (1.6x faster steps at 18,000 nodes)."""
    if not by_nodes:  # read in every residual, energy and tangent of a solve: made once per network
        def make() -> Members:
            idx, scl, *tables = law_arrays(net.laws)
            return Members(np.ascontiguousarray(net.edges[:, 0]), np.ascontiguousarray(net.edges[:, 1]),
                           net.rest_length, net.ea, net.is_cable, idx, scl, *tables)
        return net.derived("members", make)  # type: ignore[no-any-return]
    ei, ej = net.edges[:, 0], net.edges[:, 1]
    idx, scl, *tables = law_arrays(net.laws)
    order = np.lexsort((np.maximum(ei, ej), np.minimum(ei, ej)))
    if len(idx):
        idx, scl = np.ascontiguousarray(idx[order]), np.ascontiguousarray(scl[order])
    def at(a: np.ndarray) -> np.ndarray:
        return np.ascontiguousarray(a[order])

    return Members(at(ei), at(ej), at(net.rest_length), at(net.ea), at(net.is_cable), idx, scl, *tables)


def member_state(net: Network, x: FloatNx3) -> tuple[FloatArray, FloatM, FloatM]:
    """The reference twin: member vectors ``d = x_j - x_i``, lengths ``L`` and forces ``T`` (N),
    vectorized. A cable shorter than its rest length is slack and carries exactly zero."""
    d = x[net.edges[:, 1]] - x[net.edges[:, 0]]
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    if net.laws is None:
        force = net.ea * (length - net.rest_length) / net.rest_length
    else:
        force = law_forces(net.laws, length, net.rest_length, net.ea)
    force = np.where(net.is_cable & (force < 0.0), 0.0, force)
    return d, length, force


@njit(nogil=True, inline="always", error_model="numpy")
def law_force(k, length, m):  # pragma: no cover - compiled
    """(force N, tangent dT/dL N/m) of law member k (``m.term[k, 0] >= 0``) at ``length``:
    :func:`law_state` without the energy, for the relaxation (which handles linear members itself:
    with the energy, or with the linear branch in here, each step took 5x as long)."""
    l0 = m.rest[k]
    eps = (length - l0) / l0
    t = 0.0
    kt = 0.0
    for term in range(2):
        q = m.term[k, term]
        if q < 0:
            continue
        seg = law_segment(q, eps, m.strain, m.npts)
        slope = (m.force[q, seg + 1] - m.force[q, seg]) / (m.strain[q, seg + 1] - m.strain[q, seg])
        s = m.scale[k, term]
        t += s * (m.force[q, seg] + slope * (eps - m.strain[q, seg]))
        kt += s * slope / l0
    if m.cable[k] and t < 0.0:
        t = 0.0
    return t, kt


@njit(nogil=True, inline="always", error_model="numpy")
def law_state(k, length, m):  # pragma: no cover - compiled
    """(force N, tangent dT/dL N/m, stored energy J, slack) of member k at ``length``. A slack cable
    carries nothing; its tangent is still returned (the relaxation's masses do not drop with it)."""
    l0 = m.rest[k]
    ext = length - l0
    if m.term[k, 0] < 0:
        kax = m.ea[k] / l0
        t = kax * ext
        if m.cable[k] and t < 0.0:
            return 0.0, kax, 0.0, True
        return t, kax, 0.5 * kax * ext * ext, False
    eps = ext / l0
    t = 0.0
    kt = 0.0
    en = 0.0
    for term in range(2):
        q = m.term[k, term]
        if q < 0:
            continue
        seg = law_segment(q, eps, m.strain, m.npts)
        s0 = m.strain[q, seg]
        slope = (m.force[q, seg + 1] - m.force[q, seg]) / (m.strain[q, seg + 1] - s0)
        de = eps - s0
        s = m.scale[k, term]
        t += s * (m.force[q, seg] + slope * de)
        kt += s * slope / l0
        en += s * l0 * (m.energy[q, seg] + m.force[q, seg] * de + 0.5 * slope * de * de)
    if m.cable[k] and t < 0.0:
        return 0.0, kt, 0.0, True
    return t, kt, en, False


@njit(nogil=True, inline="always", error_model="numpy")
def relax_forces(x, m, r, s, slack_start):  # pragma: no cover - compiled
    """The members' pulls into ``r`` and their stiffness bounds into ``s``; returns the largest |T|.
    A slack member's tangent stays in the bound, so a node held only by slack cables moves no faster
    than when they are taut; ``slack_start`` (a net that starts all slack): a slack cable takes up its
    slack in a direction not known yet, so its stiffness bounds every axis."""
    linear_only = m.term.shape[0] == 0
    tmax = 0.0
    for k in range(m.ei.shape[0]):
        i = m.ei[k]
        j = m.ej[k]
        dx = x[j, 0] - x[i, 0]
        dy = x[j, 1] - x[i, 1]
        dz = x[j, 2] - x[i, 2]
        length = np.sqrt(dx * dx + dy * dy + dz * dz)
        if linear_only or m.term[k, 0] < 0:
            kax = m.ea[k] / m.rest[k]
            t = kax * (length - m.rest[k])
            if m.cable[k] and t < 0.0:
                t = 0.0
        else:
            t, kax = law_force(k, length, m)
        at = abs(t)
        if at > tmax:
            tmax = at
        if length > 0.0:
            inv = 1.0 / length  # one division; the rest are products
            q = t * inv
            ux = abs(dx) * inv
            uy = abs(dy) * inv
            uz = abs(dz) * inv
        else:
            q = 0.0
            ux = uy = uz = 1.0
        if slack_start and m.cable[k] and t <= 0.0:
            sx = sy = sz = kax
        else:
            coef = abs(kax - q) * (ux + uy + uz)
            aq = abs(q)
            sx = coef * ux + aq
            sy = coef * uy + aq
            sz = coef * uz + aq
        s[i, 0] += sx
        s[i, 1] += sy
        s[i, 2] += sz
        s[j, 0] += sx
        s[j, 1] += sy
        s[j, 2] += sz
        r[i, 0] += q * dx
        r[i, 1] += q * dy
        r[i, 2] += q * dz
        r[j, 0] -= q * dx
        r[j, 1] -= q * dy
        r[j, 2] -= q * dz
    return tmax


@njit(nogil=True, error_model="numpy")
def fill_kernel(x, m, loads, pos, nnz):  # noqa: C901  # pragma: no cover - compiled
    """Residual, potential energy (with the loads') and the upper-triangle CSC data of the members'
    tangent at ``x``; ``pos[k, e, p, q]``: the data position of member k's entry (p, q) of its block
    e = (i, i), (j, j), (i, j), (j, i) (-1: lower triangle or held). A slack cable adds nothing."""
    n = x.shape[0]
    linear_only = m.term.shape[0] == 0
    r = loads.copy()
    data = np.zeros(nnz)
    energy = 0.0
    for a in range(n):
        for c in range(3):
            energy -= loads[a, c] * x[a, c]
    b = np.empty(3)
    for k in range(m.ei.shape[0]):
        i = m.ei[k]
        j = m.ej[k]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if linear_only:
            kax = m.ea[k] / m.rest[k]
            ext = length - m.rest[k]
            if m.cable[k] and ext < 0.0:
                continue  # slack: zero force and stiffness
            t = kax * ext
            energy += 0.5 * kax * ext * ext
        else:
            t, kax, en, slack = law_state(k, length, m)
            if slack:
                continue
            energy += en
        if length <= 0.0:
            continue
        b[0] = d0 / length
        b[1] = d1 / length
        b[2] = d2 / length
        g = t / length
        for p in range(3):
            r[i, p] += t * b[p]
            r[j, p] -= t * b[p]
            for q in range(3):
                v = (kax - g) * b[p] * b[q]
                if p == q:
                    v += g
                e0 = pos[k, 0, p, q]
                if e0 >= 0:
                    data[e0] += v
                e1 = pos[k, 1, p, q]
                if e1 >= 0:
                    data[e1] += v
                e2 = pos[k, 2, p, q]
                if e2 >= 0:
                    data[e2] -= v
                e3 = pos[k, 3, p, q]
                if e3 >= 0:
                    data[e3] -= v
    return r, energy, data


@njit(nogil=True, error_model="numpy")
def state_kernel(x, m, loads):  # pragma: no cover - compiled
    """Residual, potential energy (with the loads') and largest |member force| at ``x``."""
    linear_only = m.term.shape[0] == 0
    r = loads.copy()
    energy = 0.0
    tmax = 0.0
    for a in range(x.shape[0]):
        for c in range(3):
            energy -= loads[a, c] * x[a, c]
    for k in range(m.ei.shape[0]):
        i = m.ei[k]
        j = m.ej[k]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if linear_only:
            ext = length - m.rest[k]
            if m.cable[k] and ext < 0.0:
                continue
            t = m.ea[k] / m.rest[k] * ext
            energy += 0.5 * t * ext
        else:
            t, _, en, slack = law_state(k, length, m)
            if slack:
                continue
            energy += en
        if abs(t) > tmax:
            tmax = abs(t)
        if length > 0.0:
            q = t / length
            r[i, 0] += q * d0
            r[i, 1] += q * d1
            r[i, 2] += q * d2
            r[j, 0] -= q * d0
            r[j, 1] -= q * d1
            r[j, 2] -= q * d2
    return r, energy, tmax
