"""The active set and the tangent stiffness: which degrees of freedom move, and the compiled
assembly of the residual, the potential energy and the tangent over them, element by element
(:mod:`core.engine.elements`).

Slack cables drop out of the tangent (zero stiffness and force while shorter than their rest
length); free nodes on the ground plane with a downward residual are held at z = 0. The
sparsity structure is worked out once per active set (:class:`Assembler`); each evaluation
only fills the numbers, as the upper triangle in CSC form for the LDL^T solver.
"""

from __future__ import annotations

import functools
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp

from core.engine.elements import TANGENT, members, membranes
from core.engine.elements.common import block_positions
from core.engine.jit import njit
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
        membranes.force_scale(x, membranes.bundle(net)) if len(net.membranes) else 0.0,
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


class _Pattern:
    """The tangent's sparsity structure over one set of active dofs: upper-triangle CSC indices and, for every
    member and element, the data positions of its blocks. It depends on the topology and the dofs alone, so one
    serves every solve of the same network (a warm catalog solve, each Newton step, the stability check)."""

    def __init__(self, net: Network, dof: np.ndarray, rows: list[tuple[np.ndarray, tuple]]) -> None:
        ends = members.bundle(net)
        pi = np.concatenate([ends.ei, *(nodes[:, p] for nodes, pairs in rows for p, _ in pairs)])
        pj = np.concatenate([ends.ej, *(nodes[:, q] for nodes, pairs in rows for _, q in pairs)])
        indptr, indices, pos = _pattern_kernel(np.ascontiguousarray(pi, dtype=np.int64),
                                               np.ascontiguousarray(pj, dtype=np.int64), dof)
        m = net.n_members
        self.pos = np.ascontiguousarray(pos[:m])
        self.element_pos = []
        at = m
        for nodes, pairs in rows:
            count = len(nodes)
            block = pos[at:at + len(pairs) * count].reshape(len(pairs), count, 4, 3, 3)
            self.element_pos.append(block_positions(block, pairs, nodes.shape[1]))
            at += len(pairs) * count
        self.n = len(indptr) - 1
        self.indptr = indptr.astype(np.int32)
        self.indices = indices.astype(np.int32)
        self.nnz = len(indices)
        self.diag_pos = self.indptr[1:] - 1  # the diagonal closes each column of an upper CSC
        self.idle: list = []
        """Factorizations of this structure no solver holds (:class:`core.engine.linsolve.SymmetricSolver`)."""
        for shared in (self.pos, *self.element_pos, self.indptr, self.indices, self.diag_pos):
            shared.flags.writeable = False  # every assembler of this structure reads the same arrays


PATTERN_CACHE = 8
"""Sparsity structures kept per process, the most recently used: a worker's warm solves of one design, the
active sets a Newton polish moves between, a stability check's."""
_patterns: OrderedDict[tuple[bytes, ...], _Pattern] = OrderedDict()


def clear_patterns() -> None:
    """Forget every cached structure (a benchmark of the cost without them)."""
    _patterns.clear()


def _pattern(net: Network, dof: np.ndarray, rows: list[tuple[np.ndarray, tuple]]) -> _Pattern:
    """The structure of ``net``'s tangent over ``dof``, from the cache when the same topology and dofs were seen
    (the key is their bytes, compared whole: no hash collision can hand back another network's structure)."""
    key = (dof.tobytes(), np.ascontiguousarray(net.edges).tobytes(), *(np.ascontiguousarray(nodes).tobytes()
                                                                       for nodes, _ in rows))
    found = _patterns.get(key)
    if found is None:
        found = _Pattern(net, dof, rows)
        _patterns[key] = found
        while len(_patterns) > PATTERN_CACHE:
            _patterns.popitem(last=False)
    else:
        _patterns.move_to_end(key)
    return found


class Assembler:
    """Tangent stiffness over one set of active dofs: the sparsity structure is worked out once per topology
    and dofs (:class:`_Pattern`, cached), each call only fills the numbers (upper triangle, CSC, for the LDL^T
    solver). The members' pairs, then each element's (:data:`core.engine.elements.TANGENT`), make the
    structure."""

    def __init__(self, net: Network, dof: np.ndarray) -> None:
        self.net = net
        self.dof = dof
        self.key = dof.tobytes()
        self._members = members.bundle(net)
        self._elements = [(module.bundle(net), kernel, perturbs) for module, kernel, perturbs in TANGENT]
        rows = [(data.nodes, module.PAIRS) for (module, _, _), (data, _, _) in zip(TANGENT, self._elements,
                                                                                   strict=True)]
        pattern = _pattern(net, np.ascontiguousarray(dof, dtype=np.int64), rows)
        self._pos = pattern.pos
        self._element_pos = pattern.element_pos
        self.n = pattern.n
        self._indptr = pattern.indptr
        self._indices = pattern.indices
        self._nnz = pattern.nnz
        self.diag_pos = pattern.diag_pos
        self.idle = pattern.idle
        self._template: sp.csc_matrix | None = None

    def upper(self, x: FloatNx3) -> tuple[FloatNx3, float, FloatArray]:
        """Residual, energy and the upper-triangle CSC data at ``x``."""
        r, energy, data = members.fill_kernel(x, self._members, self.net.loads, self._pos, self._nnz)  # type: ignore[call-arg]
        for (bundle, kernel, perturbs), pos in zip(self._elements, self._element_pos, strict=True):
            if len(bundle.nodes):
                energy += kernel(x.copy() if perturbs else x, bundle, pos, r, data, True)
        return r, float(energy), data

    def matrix(self, data: FloatArray) -> sp.csc_matrix:
        """The upper triangle holding ``data``: a new matrix object on the structure's arrays, made without
        scipy's checks of them (they were made right once, :class:`_Pattern`)."""
        template = self._template
        if template is None:
            template = self._template = sp.csc_matrix((data, self._indices, self._indptr), shape=(self.n, self.n))
        out = sp.csc_matrix.__new__(sp.csc_matrix)
        out.__dict__.update(template.__dict__)
        out.data = data
        return out

    def full(self, data: FloatArray) -> sp.csc_matrix:
        u = self.matrix(data)
        return (u + u.T - sp.diags(data[self.diag_pos])).tocsc()


_NO_DATA = np.zeros(0)


@functools.cache
def _no_positions(width: int) -> np.ndarray:
    """An element kernel's data positions when it fills no tangent (an energy and residual evaluation)."""
    return np.full((0, width, width, 3, 3), -1, np.int64)


def energy_state(net: Network, x: FloatNx3) -> tuple[float, float, FloatNx3, float]:
    """(absolute residual N, relative residual, residual array, energy J) at ``x``, compiled."""
    r, energy, tmax = members.state_kernel(x, members.bundle(net), net.loads)  # type: ignore[call-arg]
    for module, kernel, _ in TANGENT:
        bundle = module.bundle(net)
        if len(bundle.nodes):
            energy += kernel(x, bundle, _no_positions(bundle.nodes.shape[1]), r, _NO_DATA, False)
    act = active_mask(net, x, r)
    res = float(np.max(np.abs(r[act]), initial=0.0))
    scale = max(float(tmax), float(np.max(np.abs(net.loads), initial=0.0)), net.force_floor(),
                membranes.force_scale(x, membranes.bundle(net)) if len(net.membranes) else 0.0)
    return res, res / scale, r, float(energy)
