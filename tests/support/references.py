"""Closed-form reference equilibria, each with its source, built with plain numpy.

Nothing here calls the solver: these are the formulas the solver is held to.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq


def prism(n: int, *, radius: float = 1.0, height: float = 1.2, q_vertical: float = 1000.0,
          ea_cable: float = 2e5, ea_strut: float = 5e7) -> dict:
    """Regular n-strut tensegrity prism (Tibert & Pellegrino 2003, Int. J. Space Struct. 18(4),
    'Review of form-finding methods for tensegrity structures', Sec. 3; Connelly & Terrell 1995).

    Bottom node i at angle 2 pi i / n, top node i at 2 pi i / n + alpha with the twist
    alpha = pi/2 - pi/n for the vertical cable and the strut to the top node at
    alpha + 2 pi / n = pi/2 + pi/n. Force densities: strut -q_v, horizontal cables
    q_v / (2 sin(pi/n)), vertical cables q_v. Rest lengths follow from L0 = L EA / (EA + T).
    """
    a = np.pi / 2 - np.pi / n
    phi = 2 * np.pi * np.arange(n) / n
    bottom = np.c_[radius * np.cos(phi), radius * np.sin(phi), np.zeros(n)]
    top = np.c_[radius * np.cos(phi + a), radius * np.sin(phi + a), np.full(n, height)]
    nodes = np.vstack([bottom, top])
    edges, q, cable = [], [], []
    qh = q_vertical / (2 * np.sin(np.pi / n))
    for i in range(n):
        edges += [(i, (i + 1) % n), (n + i, n + (i + 1) % n), (i, n + i), (i, n + (i + 1) % n)]
        q += [qh, qh, q_vertical, -q_vertical]
        cable += [True, True, True, False]
    edges = np.array(edges)
    q = np.array(q)
    cable = np.array(cable)
    length = np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)
    force = q * length
    ea = np.where(cable, ea_cable, ea_strut)
    rest = length * ea / (ea + force)
    return dict(nodes=nodes, edges=edges, is_cable=cable, rest_length=rest, ea=ea,
                force=force, length=length, twist=a)


def force_density_net(m: int = 6, q: float = 50.0, load: float = -20.0) -> dict:
    """Force-density cable net (Schek 1974, Comput. Methods Appl. Mech. Eng. 3, 115-134):
    with fixed force densities the free coordinates solve D_ff x_f = p_f - D_fb x_b exactly.

    An (m+1) x (m+1) grid of cables on the unit square, boundary pinned, uniform vertical load.
    """
    k = m + 1
    xs, ys = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k), indexing="ij")
    nodes = np.c_[xs.ravel(), ys.ravel(), np.zeros(k * k)]
    idx = np.arange(k * k).reshape(k, k)
    edges = np.array([(idx[i, j], idx[i + 1, j]) for i in range(m) for j in range(k)]
                     + [(idx[i, j], idx[i, j + 1]) for i in range(k) for j in range(m)])
    boundary = np.zeros(k * k, dtype=bool)
    boundary[idx[0, :]] = boundary[idx[-1, :]] = boundary[idx[:, 0]] = boundary[idx[:, -1]] = True
    c = np.zeros((len(edges), k * k))
    c[np.arange(len(edges)), edges[:, 0]] = 1.0
    c[np.arange(len(edges)), edges[:, 1]] = -1.0
    d = c.T @ (q * c)
    f = ~boundary
    p = np.zeros((k * k, 3))
    p[f, 2] = load
    x = nodes.copy()
    x[f] = np.linalg.solve(d[np.ix_(f, f)], p[f] - d[np.ix_(f, boundary)] @ nodes[boundary])
    length = np.linalg.norm(x[edges[:, 1]] - x[edges[:, 0]], axis=1)
    force = q * length
    ea = 1e6
    rest = length * ea / (ea + force)
    return dict(start=nodes, nodes=x, edges=edges, fixed=boundary, loads=p, rest_length=rest,
                ea=ea, force=force)


def hanging_chain(n_links: int = 10, span: float = 8.0, link: float = 1.0, weight: float = 100.0,
                  ea: float = 1e5) -> dict:
    """Discrete elastic hanging chain (Irvine 1981, 'Cable Structures', ch. 1; the funicular of
    equal point loads): n links of rest length ``link`` between pins at equal height, a weight W
    at each interior node. Link k carries vertical force V_k = (n/2 - k - 1/2) W... written as
    V_k = W ((n - 1)/2 - k), horizontal force H from the span condition
    sum_k L_k cos(phi_k) = span with L_k = link (1 + T_k / EA), T_k = sqrt(H^2 + V_k^2).
    """
    k = np.arange(n_links)
    v = weight * ((n_links - 1) / 2 - k)

    def span_error(h: float) -> float:
        t = np.sqrt(h * h + v * v)
        return float(np.sum(link * (1 + t / ea) * h / t) - span)

    h = brentq(span_error, 1e-6, 1e9, xtol=1e-14, rtol=1e-15)
    t = np.sqrt(h * h + v * v)
    seg = link * (1 + t / ea)
    dx = seg * h / t
    dz = -seg * v / t
    nodes = np.zeros((n_links + 1, 3))
    nodes[1:, 0] = np.cumsum(dx)
    nodes[1:, 2] = np.cumsum(dz)
    return dict(nodes=nodes, force=t, horizontal=h, link=link, ea=ea, weight=weight, span=span)


def strut_distance(x: np.ndarray, first: tuple[int, int, int], second: tuple[int, int, int]) -> float:
    """Least distance (m) of two bent struts, each the polyline of its three nodes (end, crossing
    node, end): over every pair of their segments, minimised on a 401-point grid along one segment
    and exactly along the other (the independent check of crossing contacts)."""
    best = np.inf
    for p0, p1 in ((x[first[0]], x[first[1]]), (x[first[1]], x[first[2]])):
        for q0, q1 in ((x[second[0]], x[second[1]]), (x[second[1]], x[second[2]])):
            d = q1 - q0
            for s in np.linspace(0.0, 1.0, 401):
                p = p0 + s * (p1 - p0)
                t = np.clip((p - q0) @ d / (d @ d), 0.0, 1.0)
                best = min(best, float(np.linalg.norm(p - (q0 + t * d))))
    return best
