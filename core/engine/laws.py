"""Non-linear member laws: force against strain as monotone piecewise-linear tables.

A member with a law carries ``T = sum_t scale_t * g_t(eps)`` with ``eps = (L - L0) / L0`` and
``g_t`` one of the network's tables (for a knit edge: tension per metre width, N/m, scaled by the
edge's tributary width in m; two terms blend the wale-wise and the course-wise curve). A member
without one (index -1) is the linear spring ``T = EA eps``. Each table starts at (0, 0), has
increasing strains and non-decreasing forces, and goes on past its last point with its last slope;
below zero strain it goes on with its first slope, so a tension-only cable falls slack there.

:func:`law_segment` is the one compiled lookup of a table's segment, which the law members' kernels
(:mod:`core.engine.elements.members`) inline; :func:`law_forces` and :func:`law_tangents` here are the
vectorized versions for reporting.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from core.engine.jit import njit
from core.types import FloatArray, FloatM

__all__ = ["FibreLaws", "MemberLaws", "fibre_law", "fibre_values", "law_arrays", "law_forces", "law_segment",
           "law_tangents", "make_fibre_laws", "make_laws"]


@dataclass(frozen=True, eq=False)
class MemberLaws:
    """Tables (K laws, P points, padded with the last point) and each member's two terms."""

    strain: FloatArray
    """(K, P) strains of the table points (dimensionless), starting at 0."""
    force: FloatArray
    """(K, P) force per unit scale at those strains (N/m for a knit: tension per width)."""
    energy: FloatArray
    """(K, P) integral of the force from strain 0 to each point."""
    npts: np.ndarray
    """(K,) points in each table."""
    index: np.ndarray
    """(M, 2) table of each term, -1 for none; a member whose first term is -1 is linear (EA)."""
    scale: FloatArray
    """(M, 2) scale of each term (m of tributary width for a knit)."""

    def scaled(self, force: float) -> MemberLaws:
        return MemberLaws(self.strain, self.force, self.energy, self.npts, self.index, self.scale * force)


def _tables_checked(tables: Sequence[tuple[Sequence[float], Sequence[float]]]
                    ) -> tuple[FloatArray, FloatArray, FloatArray, np.ndarray]:
    """(strain, force, energy, npts) of validated monotone tables starting at (0, 0), padded with the last
    point; ValueError naming the table and point that break a rule."""
    if not tables:
        raise ValueError("laws: at least one table is needed")
    p = max(len(s) for s, _ in tables)
    k = len(tables)
    strain, force, energy = np.zeros((k, p)), np.zeros((k, p)), np.zeros((k, p))
    npts = np.zeros(k, np.int64)
    for t, (s_raw, f_raw) in enumerate(tables):
        s, f = np.asarray(s_raw, float), np.asarray(f_raw, float)
        if s.shape != f.shape or s.ndim != 1 or s.size < 2:
            raise ValueError(f"laws[{t}]: needs matching strain and force lists of at least 2 points")
        if not (np.all(np.isfinite(s)) and np.all(np.isfinite(f))):
            raise ValueError(f"laws[{t}]: strains and forces must be finite")
        if s[0] != 0.0 or f[0] != 0.0:
            raise ValueError(f"laws[{t}]: the first point must be (0, 0), got ({s[0]}, {f[0]})")
        bad = np.flatnonzero(np.diff(s) <= 0.0)
        if bad.size:
            raise ValueError(f"laws[{t}].strain[{bad[0] + 1}]: strains must increase")
        bad = np.flatnonzero(np.diff(f) < 0.0)
        if bad.size:
            raise ValueError(f"laws[{t}].force[{bad[0] + 1}]: forces must not decrease (a monotone law)")
        if f[-1] <= 0.0:
            raise ValueError(f"laws[{t}]: the law carries no force")
        n = s.size
        e = np.r_[0.0, np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(s))]
        strain[t, :n], force[t, :n], energy[t, :n] = s, f, e
        strain[t, n:], force[t, n:], energy[t, n:] = s[-1], f[-1], e[-1]
        npts[t] = n
    return strain, force, energy, npts


def make_laws(tables: Sequence[tuple[Sequence[float], Sequence[float]]], index: object, scale: object
              ) -> MemberLaws:
    """Validated :class:`MemberLaws` from ``(strains, forces)`` tables and per-member terms.

    Raises ValueError naming the table and point that break a rule.
    """
    strain, force, energy, npts = _tables_checked(tables)
    k = len(tables)
    idx = np.array(index, dtype=np.int64).reshape(-1, 2)
    scl = np.array(scale, dtype=np.float64).reshape(-1, 2)
    if idx.shape != scl.shape:
        raise ValueError("laws: index and scale need one pair per member")
    if np.any((idx < -1) | (idx >= k)):
        raise ValueError(f"laws.index: table indices must be -1 or in 0..{k - 1}")
    if np.any(~np.isfinite(scl)) or np.any(scl < 0.0):
        raise ValueError("laws.scale: scales must be finite and >= 0")
    return MemberLaws(strain, force, energy, npts, idx, scl)


def law_arrays(laws: MemberLaws | None) -> tuple[np.ndarray, ...]:
    """The kernels' law arguments; a network without laws gets empty per-member arrays, which the
    kernels take as "every member linear" and then run the linear spring inline (the law's
    general path costs the relaxation several times its time)."""
    if laws is None:
        return (np.zeros((0, 2), np.int64), np.zeros((0, 2)), np.zeros((1, 2)), np.zeros((1, 2)),
                np.zeros((1, 2)), np.full(1, 2, np.int64))
    return laws.index, laws.scale, laws.strain, laws.force, laws.energy, laws.npts


def _tables(laws: MemberLaws, eps: FloatM, with_slope: bool) -> FloatM:
    out = np.zeros_like(eps)
    for term in range(2):
        q = laws.index[:, term]
        for t in np.unique(q[q >= 0]):
            sel = q == t
            n = int(laws.npts[t])
            s, f = laws.strain[t, :n], laws.force[t, :n]
            e = eps[sel]
            seg = np.clip(np.searchsorted(s, e, side="right") - 1, 0, n - 2)
            slope = (f[seg + 1] - f[seg]) / (s[seg + 1] - s[seg])
            value = slope if with_slope else f[seg] + slope * (e - s[seg])
            out[sel] += laws.scale[sel, term] * value
    return out


def law_forces(laws: MemberLaws, length: FloatM, rest: FloatM, ea: FloatM) -> FloatM:
    """Member forces (N), vectorized; linear members (index -1) get ``EA eps``."""
    eps = (length - rest) / rest
    linear = laws.index[:, 0] < 0
    return np.where(linear, ea * eps, _tables(laws, eps, with_slope=False))


def law_tangents(laws: MemberLaws, length: FloatM, rest: FloatM, ea: FloatM) -> FloatM:
    """Tangent axial stiffness ``dT/deps`` (N) at each member's length: the EA a linear member has."""
    eps = (length - rest) / rest
    linear = laws.index[:, 0] < 0
    return np.where(linear, ea, _tables(laws, eps, with_slope=True))


@njit(nogil=True, inline="always", error_model="numpy")
def law_segment(q, eps, strain, npts):  # pragma: no cover - compiled
    """The segment of table ``q`` that holds strain ``eps``: the first below the first point, the last
    past the last (both go on with their slope)."""
    n = npts[q]
    if eps >= strain[q, n - 1]:
        return n - 2
    seg = 0
    while seg < n - 2 and eps >= strain[q, seg + 1]:
        seg += 1
    return seg


FIBRE_ONSET = 0.005
"""Half-width h of the smoothed onset of a fibre family's tension (strain): below -h it carries nothing,
above h it follows its table, between the two a quadratic ramp joins them with a continuous tangent
(the tension at zero strain is ``s0 h / 4``, s0 the table's first slope: 0.1 N/m for the default knit),
so that Newton sees no kink where slack fabric becomes taut. Never more than half the first table strain."""


@dataclass(frozen=True, eq=False)
class FibreLaws:
    """Tension per width of the fibre families of a membrane (:mod:`core.engine.elements.membranes`):
    tables (K laws, P points) with a smoothed onset, and each triangle's families."""

    strain: FloatArray
    """(K, P) strains of the table points, from 0."""
    force: FloatArray
    """(K, P) tension per unit width (N/m) at those strains."""
    energy: FloatArray
    """(K, P) integral of the tension from strain 0 to each point (J/m^2)."""
    npts: np.ndarray
    """(K,) points in each table."""
    onset: FloatArray
    """(K,) half-width of each table's smoothed onset, strain (0: a sharp kink)."""


def make_fibre_laws(tables: Sequence[tuple[Sequence[float], Sequence[float]]], onset: float = FIBRE_ONSET
                    ) -> FibreLaws:
    """Validated :class:`FibreLaws` (monotone tables from (0, 0), tension per width N/m against strain)."""
    strain, force, energy, npts = _tables_checked(tables)
    if not (np.isfinite(onset) and onset >= 0.0):
        raise ValueError(f"laws.onset: must be a finite number >= 0 (got {onset})")
    h = np.minimum(float(onset), 0.5 * strain[:, 1])
    return FibreLaws(strain, force, energy, npts, h)


@njit(nogil=True, inline="always", error_model="numpy")
def fibre_law(q, eps, strain, force, energy, npts, onset):  # pragma: no cover - compiled
    """(tension per width N/m, its slope dT/deps, energy per area J/m^2) of fibre table ``q`` at strain
    ``eps``: zero below ``-h``, the quadratic ramp ``s0 (eps + h)^2 / (4 h)`` on ``(-h, h)``, the table (and
    past its end its last slope) above, with the energy's constant ``s0 h^2 / 6`` that keeps it continuous."""
    h = onset[q]
    s0 = (force[q, 1] - force[q, 0]) / (strain[q, 1] - strain[q, 0])
    if eps <= -h or (h == 0.0 and eps <= 0.0):
        return 0.0, 0.0, 0.0
    if eps < h:
        u = eps + h
        return s0 * u * u / (4.0 * h), s0 * u / (2.0 * h), s0 * u * u * u / (12.0 * h)
    seg = law_segment(q, eps, strain, npts)
    slope = (force[q, seg + 1] - force[q, seg]) / (strain[q, seg + 1] - strain[q, seg])
    d = eps - strain[q, seg]
    return (force[q, seg] + slope * d, slope,
            energy[q, seg] + force[q, seg] * d + 0.5 * slope * d * d + s0 * h * h / 6.0)


def fibre_values(laws: FibreLaws, table: np.ndarray, eps: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(tension N/m, slope, energy J/m^2) of tables ``table`` at strains ``eps``, vectorized (reports, the
    reference twin): the same function as :func:`fibre_law`."""
    t_out, k_out, e_out = np.zeros_like(eps), np.zeros_like(eps), np.zeros_like(eps)
    for q in np.unique(table[table >= 0]):
        sel = table == q
        n = int(laws.npts[q])
        s, f, en = laws.strain[q, :n], laws.force[q, :n], laws.energy[q, :n]
        h = float(laws.onset[q])
        s0 = (f[1] - f[0]) / (s[1] - s[0])
        e = eps[sel]
        seg = np.clip(np.searchsorted(s, e, side="right") - 1, 0, n - 2)
        slope = (f[seg + 1] - f[seg]) / (s[seg + 1] - s[seg])
        d = e - s[seg]
        t = f[seg] + slope * d
        en_v = en[seg] + f[seg] * d + 0.5 * slope * d * d + s0 * h * h / 6.0
        u = e + h
        ramp = (e > -h) & (e < h) if h > 0.0 else np.zeros(e.shape, bool)
        off = (e <= -h) if h > 0.0 else (e <= 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(ramp, s0 * u * u / (4 * h), t)
            slope = np.where(ramp, s0 * u / (2 * h), slope)
            en_v = np.where(ramp, s0 * u ** 3 / (12 * h), en_v)
        t_out[sel] = np.where(off, 0.0, t)
        k_out[sel] = np.where(off, 0.0, slope)
        e_out[sel] = np.where(off, 0.0, en_v)
    return t_out, k_out, e_out
