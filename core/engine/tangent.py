"""The active set and the tangent stiffness: which degrees of freedom move, and the compiled
assembly of the residual, the potential energy and the tangent over them.

Slack cables drop out of the tangent (zero stiffness and force while shorter than their rest
length); free nodes on the ground plane with a downward residual are held at z = 0. The
sparsity structure is worked out once per active set (:class:`Assembler`); each evaluation
only fills the numbers, as the upper triangle in CSC form for the LDL^T solver.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from core.engine.contact import CONTACT_HOLD, gap_gradient
from core.engine.folds import fold_gradient
from core.engine.jit import njit
from core.engine.laws import law_arrays
from core.engine.mechanics import residual
from core.engine.network import Network
from core.types import BoolNx3, FloatArray, FloatNx3

__all__ = ["GROUND_GAP", "Assembler", "active_mask", "energy_state", "residual_norms"]

GROUND_GAP = 1e-12
"""Height (in units of the network size) below which a node counts as touching the ground."""


def active_mask(net: Network, x: FloatNx3, r: FloatNx3) -> BoolNx3:
    """Degrees of freedom that move: free, and not a node pressed onto the ground."""
    act = net.free.copy()
    if net.ground:
        gap = GROUND_GAP * net.size()
        pressed = (x[:, 2] <= gap) & (r[:, 2] <= 0.0)
        act[:, 2] &= ~pressed
    return act


def residual_norms(net: Network, x: FloatNx3) -> tuple[float, float, FloatNx3, FloatArray]:
    """(absolute N, relative, residual array, member forces) at ``x``."""
    r, _, force = residual(net, x)
    act = active_mask(net, x, r)
    res = float(np.max(np.abs(r[act]), initial=0.0))
    scale = max(
        float(np.max(np.abs(force), initial=0.0)),
        float(np.max(np.abs(net.loads), initial=0.0)),
        net.force_floor(),
    )
    rel = res / scale
    return res, rel, r, force


@njit(nogil=True)
def _pattern_kernel(ei, ej, dof):  # noqa: C901, PLR0915  # pragma: no cover - compiled
    """Upper-triangle CSC structure of the tangent over the active dofs (numbered in node and axis order,
    -1 where held), and for every member the data position of each of its 4 x 3 x 3 block entries (-1:
    lower triangle or held dof).

    Column ``c`` (node a, axis p) holds the active dofs <= c of node a and of its neighbours,
    sorted, so the diagonal closes each column."""
    n = dof.shape[0] // 3
    m = ei.shape[0]
    deg = np.zeros(n + 1, np.int64)
    for k in range(m):
        deg[ei[k] + 1] += 1
        deg[ej[k] + 1] += 1
    for a in range(n):
        deg[a + 1] += deg[a]
    adj = np.empty(2 * m, np.int64)
    fill = deg[:-1].copy()
    for k in range(m):
        adj[fill[ei[k]]] = ej[k]
        fill[ei[k]] += 1
        adj[fill[ej[k]]] = ei[k]
        fill[ej[k]] += 1
    ndof = 0
    for q in range(dof.shape[0]):
        if dof[q] >= 0:
            ndof += 1
    indptr = np.zeros(ndof + 1, np.int64)
    cap = 0
    for a in range(n):
        cap += 3 * 3 * (deg[a + 1] - deg[a] + 1)
    indices = np.empty(cap, np.int64)
    near = np.empty(n, np.int64)  # node a's neighbours below it and a itself, ascending, no repeats
    seen = np.full(n, -1, np.int64)
    nnz = 0
    for a in range(n):
        count = 0
        for t in range(deg[a], deg[a + 1] + 1):
            b = a if t == deg[a + 1] else adj[t]
            if b <= a and seen[b] != a:
                seen[b] = a
                u = count  # insertion sort: a node has a handful of neighbours
                while u > 0 and near[u - 1] > b:
                    near[u] = near[u - 1]
                    u -= 1
                near[u] = b
                count += 1
        # active dofs are numbered in node and axis order, so walking the sorted nodes lists each
        # column's rows in order (no sort per column)
        for p in range(3):
            c = dof[3 * a + p]
            if c < 0:
                continue
            for t in range(count):
                b = near[t]
                for q in range(3):
                    d = dof[3 * b + q]
                    if d >= 0 and d <= c:
                        indices[nnz] = d
                        nnz += 1
            indptr[c + 1] = nnz
    indices = indices[:nnz]
    pos = np.full((m, 4, 3, 3), -1, np.int64)
    for k in range(m):
        i = ei[k]
        j = ej[k]
        for p in range(3):
            for q in range(3):
                for e in range(4):
                    row = dof[3 * (i if e == 0 or e == 2 else j) + p]
                    col = dof[3 * (i if e == 0 or e == 3 else j) + q]
                    if row < 0 or col < 0 or row > col:
                        continue
                    lo = indptr[col]
                    hi = indptr[col + 1]
                    while lo < hi:  # binary search of row in the sorted column
                        mid = (lo + hi) // 2
                        if indices[mid] < row:
                            lo = mid + 1
                        else:
                            hi = mid
                    pos[k, e, p, q] = lo
    return indptr, indices, pos


@njit(nogil=True, inline="always", error_model="numpy")
def _table(q, eps, ls, lf, le, ln):  # pragma: no cover - compiled
    """(g, dg/deps, integral of g from 0) of table q at strain eps."""
    n = ln[q]
    seg = 0
    if eps >= ls[q, n - 1]:
        seg = n - 2
    else:
        while seg < n - 2 and eps >= ls[q, seg + 1]:
            seg += 1
    s0 = ls[q, seg]
    slope = (lf[q, seg + 1] - lf[q, seg]) / (ls[q, seg + 1] - s0)
    de = eps - s0
    g = lf[q, seg] + slope * de
    return g, slope, le[q, seg] + lf[q, seg] * de + 0.5 * slope * de * de


@njit(nogil=True, inline="always", error_model="numpy")
def law_state(k, length, rest, ea, cable, idx, scl, ls, lf, le, ln):  # pragma: no cover - compiled
    """(force N, tangent dT/dL N/m, stored energy J, slack) of member k at ``length``.

    A slack cable (or knit edge) carries nothing; its tangent is still returned so that the
    relaxation's masses do not drop when it goes slack."""
    l0 = rest[k]
    ext = length - l0
    if idx[k, 0] < 0:
        kax = ea[k] / l0
        t = kax * ext
        if cable[k] and t < 0.0:
            return 0.0, kax, 0.0, True
        return t, kax, 0.5 * kax * ext * ext, False
    eps = ext / l0
    t = 0.0
    kt = 0.0
    en = 0.0
    for term in range(2):
        q = idx[k, term]
        if q < 0:
            continue
        g, dg, gi = _table(q, eps, ls, lf, le, ln)
        s = scl[k, term]
        t += s * g
        kt += s * dg / l0
        en += s * l0 * gi
    if cable[k] and t < 0.0:
        return 0.0, kt, 0.0, True
    return t, kt, en, False


@njit(nogil=True, error_model="numpy")
def _fill_kernel(x, ei, ej, rest, ea, cable, idx, scl, ls, lf, le, ln, loads, pos, nnz):  # noqa: C901  # pragma: no cover - compiled
    """Residual, potential energy and the upper-triangle CSC data of the tangent at ``x``.

    Member block ``(k_t - T/L) b b^T + (T/L) I`` (``k_t = dT/dL``, EA/L0 for a linear member)
    enters as +blk at (i, i) and (j, j) and -blk
    at (i, j) and (j, i); a slack cable contributes nothing (its entries stay explicit zeros).
    """
    n = x.shape[0]
    linear_only = idx.shape[0] == 0
    r = loads.copy()
    data = np.zeros(nnz)
    energy = 0.0
    for a in range(n):
        for c in range(3):
            energy -= loads[a, c] * x[a, c]
    b = np.empty(3)
    for k in range(ei.shape[0]):
        i = ei[k]
        j = ej[k]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if linear_only:
            kax = ea[k] / rest[k]
            ext = length - rest[k]
            if cable[k] and ext < 0.0:
                continue  # slack: zero force and stiffness
            t = kax * ext
            energy += 0.5 * kax * ext * ext
        else:
            t, kax, en, slack = law_state(k, length, rest, ea, cable, idx, scl, ls, lf, le, ln)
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
def _state_kernel(x, ei, ej, rest, ea, cable, idx, scl, ls, lf, le, ln, loads):  # pragma: no cover - compiled
    """Residual, potential energy and largest |member force| at ``x``."""
    linear_only = idx.shape[0] == 0
    r = loads.copy()
    energy = 0.0
    tmax = 0.0
    for a in range(x.shape[0]):
        for c in range(3):
            energy -= loads[a, c] * x[a, c]
    for k in range(ei.shape[0]):
        i = ei[k]
        j = ej[k]
        d0 = x[j, 0] - x[i, 0]
        d1 = x[j, 1] - x[i, 1]
        d2 = x[j, 2] - x[i, 2]
        length = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        if linear_only:
            ext = length - rest[k]
            if cable[k] and ext < 0.0:
                continue
            t = ea[k] / rest[k] * ext
            energy += 0.5 * t * ext
        else:
            t, _, en, slack = law_state(k, length, rest, ea, cable, idx, scl, ls, lf, le, ln)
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


@njit(nogil=True, error_model="numpy")
def _hinge_kernel(x, hi, hk, hpos, r, data, with_tangent):  # noqa: C901, PLR0915  # pragma: no cover - compiled
    """The bent struts' forces into ``r`` and (``with_tangent``) their tangent into ``data``;
    returns their energy. The compiled twin of :func:`core.engine.bending.hinge_forces`, with
    the Hessian of ``k (1 - cos theta)``: in (u, v) = (x_b - x_a, x_c - x_b), with a = |u|,
    b = |v|, p = u.v, c = p / (a b),

        d2c/du2  = -(v u^T + u v^T) / (a^3 b) - p I / (a^3 b) + 3 p u u^T / (a^5 b)
        d2c/dudv = I / (a b) - v v^T / (a b^3) - u u^T / (a^3 b) + p u v^T / (a^3 b^3)

    (d2c/dv2 likewise), mapped to the nodes by x_a -> -u, x_b -> u - v, x_c -> v. ``hpos`` holds,
    per hinge, the data positions of its node pairs (a, b), (b, c), (a, c) as the members'."""
    energy = 0.0
    huu = np.empty((3, 3))
    huv = np.empty((3, 3))
    hvv = np.empty((3, 3))
    blk = np.empty((6, 3, 3))
    u = np.empty(3)
    v = np.empty(3)
    for h in range(hi.shape[0]):
        ia = hi[h, 0]
        ib = hi[h, 1]
        ic = hi[h, 2]
        for p in range(3):
            u[p] = x[ib, p] - x[ia, p]
            v[p] = x[ic, p] - x[ib, p]
        a = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
        b = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        if a <= 0.0 or b <= 0.0:
            continue
        pp = u[0] * v[0] + u[1] * v[1] + u[2] * v[2]
        c = pp / (a * b)
        k = hk[h]
        energy += k * (1.0 - c)
        for p in range(3):
            gu = v[p] / (a * b) - c * u[p] / (a * a)
            gv = u[p] / (a * b) - c * v[p] / (b * b)
            r[ia, p] -= k * gu
            r[ib, p] += k * (gu - gv)
            r[ic, p] += k * gv
        if not with_tangent:
            continue
        a3b = a * a * a * b
        ab3 = a * b * b * b
        for p in range(3):
            for q in range(3):
                eye = 1.0 if p == q else 0.0
                huu[p, q] = (-(v[p] * u[q] + u[p] * v[q]) - pp * eye) / a3b + 3.0 * pp * u[p] * u[q] / (a3b * a * a)
                hvv[p, q] = (-(u[p] * v[q] + v[p] * u[q]) - pp * eye) / ab3 + 3.0 * pp * v[p] * v[q] / (ab3 * b * b)
                huv[p, q] = (eye / (a * b) - v[p] * v[q] / ab3 - u[p] * u[q] / a3b
                             + pp * u[p] * v[q] / (a3b * b * b))
        # node blocks of -k d2c: (a,a), (b,b), (c,c), (a,b), (b,c), (a,c)
        for p in range(3):
            for q in range(3):
                blk[0, p, q] = -k * huu[p, q]
                blk[1, p, q] = -k * (huu[p, q] - huv[p, q] - huv[q, p] + hvv[p, q])
                blk[2, p, q] = -k * hvv[p, q]
                blk[3, p, q] = -k * (huv[p, q] - huu[p, q])
                blk[4, p, q] = -k * (huv[p, q] - hvv[p, q])
                blk[5, p, q] = k * huv[p, q]
        for p in range(3):
            for q in range(3):
                # diagonal blocks: (a,a) and (b,b) from the pair (a,b), (c,c) from the pair (b,c)
                e = hpos[h, 0, 0, p, q]
                if e >= 0:
                    data[e] += blk[0, p, q]
                e = hpos[h, 0, 1, p, q]
                if e >= 0:
                    data[e] += blk[1, p, q]
                e = hpos[h, 1, 1, p, q]
                if e >= 0:
                    data[e] += blk[2, p, q]
                # off-diagonal blocks, each pair's (i, j) and its transpose (j, i)
                for t in range(3):
                    e = hpos[h, t, 2, p, q]
                    if e >= 0:
                        data[e] += blk[3 + t, p, q]
                    e = hpos[h, t, 3, p, q]
                    if e >= 0:
                        data[e] += blk[3 + t, q, p]
    return energy


CONTACT_FD_STEP = 1e-7
"""Step of the central differences of a contact's gap gradient, in units of its struts' length."""


@njit(nogil=True, error_model="numpy")
def _contact_kernel(x, ci, cd, cs, ck, cpos, r, data, with_tangent):  # noqa: C901  # pragma: no cover - compiled
    """The contacts' penalty ``k g^2 / 2`` (g < 0) into ``r`` (forces ``-k g grad g``) and
    (``with_tangent``) ``k (grad g grad g^T + g d2g)`` into ``data``; returns the energy. A contact
    that touches without pressing (0 <= g < CONTACT_HOLD d, where relaxation leaves it) is held in
    the tangent, so that Newton's first step does not pass the struts through each other. ``d2g`` is
    the central difference of the exact gradient (:func:`core.engine.contact.gap_gradient`), an
    18 x 18 block per active contact. ``cpos[q, P, Q]``: data positions of the block of row q's
    nodes P and Q (-1: lower triangle or held)."""
    energy = 0.0
    grad = np.empty((6, 3))
    gp = np.empty((6, 3))
    gm = np.empty((6, 3))
    hess = np.empty((18, 18))
    for q in range(ci.shape[0]):
        g = gap_gradient(x, ci, q, cd[q], cs[q], grad)
        if not (g < CONTACT_HOLD * abs(cd[q])):
            continue
        if g > 0.0:
            g = 0.0  # touching, not pressed: no force, but held in the tangent
        k = ck[q]
        energy += 0.5 * k * g * g
        for a in range(6):
            node = ci[q, a]
            for p in range(3):
                r[node, p] -= k * g * grad[a, p]
        if not with_tangent:
            continue
        span = 0.0
        for a in range(3):
            du = x[ci[q, 2], a] - x[ci[q, 0], a]
            dw = x[ci[q, 5], a] - x[ci[q, 3], a]
            span += du * du + dw * dw
        h = CONTACT_FD_STEP * np.sqrt(span)
        for b in range(6):
            node = ci[q, b]
            for p in range(3):
                keep = x[node, p]
                x[node, p] = keep + h
                gap_gradient(x, ci, q, cd[q], cs[q], gp)
                x[node, p] = keep - h
                gap_gradient(x, ci, q, cd[q], cs[q], gm)
                x[node, p] = keep
                for a in range(6):
                    for c in range(3):
                        hess[3 * a + c, 3 * b + p] = (gp[a, c] - gm[a, c]) / (2.0 * h)
        for i in range(18):
            for j in range(i + 1, 18):
                mean = 0.5 * (hess[i, j] + hess[j, i])
                hess[i, j] = mean
                hess[j, i] = mean
        for a in range(6):
            for b in range(6):
                for p in range(3):
                    for c in range(3):
                        e = cpos[q, a, b, p, c]
                        if e >= 0:
                            data[e] += k * (grad[a, p] * grad[b, c] + g * hess[3 * a + p, 3 * b + c])
    return energy


FOLD_FD_STEP = 1e-7
"""Step of the central differences of a fold's gradient, in units of its edge's length."""


@njit(nogil=True, error_model="numpy")
def _fold_kernel(x, fi, fk, fpos, r, data, with_tangent):  # noqa: C901  # pragma: no cover - compiled
    """The folds' forces ``k grad c`` into ``r`` and (``with_tangent``) their tangent ``-k d2c`` into
    ``data``; returns their energy ``k (1 - c)``. ``d2c`` is the central difference of the exact
    gradient (:func:`core.engine.folds.fold_gradient`), a 12 x 12 block a fold, symmetrized.
    ``fpos[q, P, Q]``: data positions of the block of the fold's nodes P and Q (-1: lower triangle or
    held)."""
    energy = 0.0
    grad = np.empty((4, 3))
    gp = np.empty((4, 3))
    gm = np.empty((4, 3))
    hess = np.empty((12, 12))
    for q in range(fi.shape[0]):
        c, _ = fold_gradient(x, fi, q, grad)
        k = fk[q]
        energy += k * (1.0 - c)
        for a in range(4):
            node = fi[q, a]
            for p in range(3):
                r[node, p] += k * grad[a, p]
        if not with_tangent or k == 0.0:
            continue
        span = 0.0
        for a in range(3):
            d = x[fi[q, 1], a] - x[fi[q, 0], a]
            span += d * d
        h = FOLD_FD_STEP * np.sqrt(span)
        for b in range(4):
            node = fi[q, b]
            for p in range(3):
                keep = x[node, p]
                x[node, p] = keep + h
                fold_gradient(x, fi, q, gp)
                x[node, p] = keep - h
                fold_gradient(x, fi, q, gm)
                x[node, p] = keep
                for a in range(4):
                    for t in range(3):
                        hess[3 * a + t, 3 * b + p] = (gp[a, t] - gm[a, t]) / (2.0 * h)
        for i in range(12):
            for j in range(i + 1, 12):
                mean = 0.5 * (hess[i, j] + hess[j, i])
                hess[i, j] = mean
                hess[j, i] = mean
        for a in range(4):
            for b in range(4):
                for p in range(3):
                    for t in range(3):
                        e = fpos[q, a, b, p, t]
                        if e >= 0:
                            data[e] -= k * hess[3 * a + p, 3 * b + t]
    return energy


_NO_POS = np.full((0, 3, 4, 3, 3), -1, np.int64)
_NO_FPOS = np.full((0, 4, 4, 3, 3), -1, np.int64)
_FPAIRS = [(p, q) for p in range(4) for q in range(p + 1, 4)]
_NO_CPOS = np.full((0, 6, 6, 3, 3), -1, np.int64)
_PAIRS = [(p, q) for p in range(6) for q in range(p + 1, 6)]


class Assembler:
    """Tangent stiffness over one set of active dofs: the sparsity structure is worked out once,
    each call only fills the numbers (upper triangle, CSC, for the LDL^T solver). Bent struts'
    hinges couple their three nodes: their node pairs join the members' in the structure."""

    def __init__(self, net: Network, dof: np.ndarray) -> None:
        self.net = net
        self.dof = dof
        self.key = dof.tobytes()
        self._ei = np.ascontiguousarray(net.edges[:, 0])
        self._ej = np.ascontiguousarray(net.edges[:, 1])
        m, hinges, contacts, folds = net.n_members, net.hinges, net.contacts, net.folds
        pi = np.r_[self._ei, hinges[:, 0], hinges[:, 1], hinges[:, 0], *(contacts[:, p] for p, _ in _PAIRS),
                   *(folds[:, p] for p, _ in _FPAIRS)]
        pj = np.r_[self._ej, hinges[:, 1], hinges[:, 2], hinges[:, 2], *(contacts[:, q] for _, q in _PAIRS),
                   *(folds[:, q] for _, q in _FPAIRS)]
        indptr, indices, pos = _pattern_kernel(np.ascontiguousarray(pi, dtype=np.int64),
                                               np.ascontiguousarray(pj, dtype=np.int64), dof)
        self._pos = np.ascontiguousarray(pos[:m])
        h = len(hinges)
        self._hpos = np.ascontiguousarray(pos[m:m + 3 * h].reshape(3, h, 4, 3, 3).transpose(1, 0, 2, 3, 4))
        c = len(contacts)
        cpos = np.full((c, 6, 6, 3, 3), -1, np.int64)
        at = pos[m + 3 * h:m + 3 * h + len(_PAIRS) * c].reshape(len(_PAIRS), c, 4, 3, 3)
        for t, (p, q) in enumerate(_PAIRS):
            cpos[:, p, p], cpos[:, q, q] = at[t, :, 0], at[t, :, 1]
            cpos[:, p, q], cpos[:, q, p] = at[t, :, 2], at[t, :, 3]
        self._cpos = cpos
        f = len(folds)
        fpos = np.full((f, 4, 4, 3, 3), -1, np.int64)
        at = pos[m + 3 * h + len(_PAIRS) * c:].reshape(len(_FPAIRS), f, 4, 3, 3)
        for t, (p, q) in enumerate(_FPAIRS):
            fpos[:, p, p], fpos[:, q, q] = at[t, :, 0], at[t, :, 1]
            fpos[:, p, q], fpos[:, q, p] = at[t, :, 2], at[t, :, 3]
        self._fpos = fpos
        self.n = len(indptr) - 1
        self._indptr = indptr.astype(np.int32)
        self._indices = indices.astype(np.int32)
        self._nnz = len(indices)
        self.diag_pos = self._indptr[1:] - 1  # the diagonal closes each column of an upper CSC
        self._laws = law_arrays(net.laws)

    def upper(self, x: FloatNx3) -> tuple[FloatNx3, float, FloatArray]:
        """Residual, energy and the upper-triangle CSC data at ``x``."""
        net = self.net
        r, energy, data = _fill_kernel(x, self._ei, self._ej, net.rest_length, net.ea, net.is_cable,  # type: ignore[call-arg]
                                       *self._laws, net.loads, self._pos, self._nnz)
        if len(net.hinges):
            energy += _hinge_kernel(x, net.hinges, net.hinge_stiffness, self._hpos, r, data, True)  # type: ignore[call-arg]
        if len(net.contacts):
            energy += _contact_kernel(x.copy(), net.contacts, net.contact_gap, net.contact_sign,  # type: ignore[call-arg]
                                      net.contact_stiffness, self._cpos, r, data, True)
        if len(net.folds):
            energy += _fold_kernel(x.copy(), net.folds, net.fold_stiffness, self._fpos, r, data, True)  # type: ignore[call-arg]
        return r, float(energy), data

    def matrix(self, data: FloatArray) -> sp.csc_matrix:
        return sp.csc_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))

    def full(self, data: FloatArray) -> sp.csc_matrix:
        u = self.matrix(data)
        return (u + u.T - sp.diags(data[self.diag_pos])).tocsc()


def energy_state(net: Network, x: FloatNx3) -> tuple[float, float, FloatNx3, float]:
    """(absolute residual N, relative residual, residual array, energy J) at ``x``, compiled."""
    r, energy, tmax = _state_kernel(x, net.edges[:, 0], net.edges[:, 1], net.rest_length, net.ea, net.is_cable,  # type: ignore[call-arg]
                                    *law_arrays(net.laws), net.loads)
    if len(net.hinges):
        energy += _hinge_kernel(x, net.hinges, net.hinge_stiffness, _NO_POS, r, np.zeros(0), False)  # type: ignore[call-arg]
    if len(net.contacts):
        energy += _contact_kernel(x, net.contacts, net.contact_gap, net.contact_sign,  # type: ignore[call-arg]
                                  net.contact_stiffness, _NO_CPOS, r, np.zeros(0), False)
    if len(net.folds):
        energy += _fold_kernel(x.copy(), net.folds, net.fold_stiffness, _NO_FPOS, r, np.zeros(0), False)  # type: ignore[call-arg]
    act = active_mask(net, x, r)
    res = float(np.max(np.abs(r[act]), initial=0.0))
    scale = max(float(tmax), float(np.max(np.abs(net.loads), initial=0.0)), net.force_floor())
    return res, res / scale, r, float(energy)
