"""Benchmark networks: pavilion-like petal shells of growing size.

A stand-in for the shell design model (reciprocal crosses on petal wedges, a
Delaunay cable net restricted to each petal and the hub, outer strut ends
pinned on a contracted footprint, ground on). Sizes: ``scale=1`` is the
180-node, ~600-member pavilion-sized network; 10 and 100 are 10x and 100x.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import Delaunay

from core.engine.network import Network, build_network


def petal_shell(scale: int = 1, *, n_petals: int = 3, stretch: float = 1.8,
                ea_strut: float = 2.0e6, ea_cable: float = 2.0e3) -> tuple[Network, np.ndarray]:
    """The network and an upward-bias perturbation (m) for it."""
    rows = int(round(5 * np.sqrt(scale)))
    cols = max(3, int(round(3 * np.sqrt(scale))))
    r0, r1 = 0.4, 3.2
    half = 0.8 * np.pi / n_petals
    pts, struts = [], []
    dr = (r1 - r0) / rows
    for p in range(n_petals):
        base = 2 * np.pi * p / n_petals
        for a in range(rows):
            rho = r0 + (a + 0.5) * dr
            dth = 2 * half / cols
            for b in range(cols):
                th = base - half + (b + 0.5) * dth
                c = np.array([rho * np.cos(th), rho * np.sin(th)])
                radial = np.array([np.cos(th), np.sin(th)])
                tang = np.array([-np.sin(th), np.cos(th)])
                lw = 0.45 * dr
                lc = 0.45 * rho * dth
                k = len(pts)
                pts += [c - lw * radial, c + lw * radial, c - lc * tang, c + lc * tang]
                struts += [(k, k + 1, 2 * lw), (k + 2, k + 3, 2 * lc)]
    xy = np.array(pts)
    petal = np.repeat(np.arange(n_petals), rows * cols * 4)
    tri = Delaunay(xy).simplices
    e = np.sort(np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]]), axis=1)
    e = np.unique(e, axis=0)
    rad = np.linalg.norm(xy, axis=1)
    same = petal[e[:, 0]] == petal[e[:, 1]]
    hub = (rad[e[:, 0]] < r0 + dr) & (rad[e[:, 1]] < r0 + dr)
    strut_pairs = {(min(i, j), max(i, j)) for i, j, _ in struts}
    keep = (same | hub) & np.array([(i, j) not in strut_pairs for i, j in e])
    cables = e[keep]
    flat = np.linalg.norm(xy[cables[:, 1]] - xy[cables[:, 0]], axis=1)
    s = np.array(struts)
    edges = np.vstack([s[:, :2].astype(int), cables])
    rest = np.concatenate([s[:, 2] * stretch, flat])
    cable = np.concatenate([np.zeros(len(s), bool), np.ones(len(cables), bool)])
    ea = np.where(cable, ea_cable, ea_strut)
    nodes = np.c_[xy, np.zeros(len(xy))]
    fixed = np.zeros_like(nodes, dtype=bool)
    for p in range(n_petals):
        idx = np.flatnonzero(petal == p)
        outer = idx[np.argsort(rad[idx])[-cols:]]
        fixed[outer] = True
        nodes[outer, :2] *= 0.75
    net = build_network(nodes=nodes, edges=edges, is_cable=cable, rest_length=rest, ea=ea,
                        fixed=fixed, ground=True)
    lift = np.zeros_like(nodes)
    lift[:, 2] = 0.3 * np.clip(1.0 - (rad / r1) ** 2, 0.0, None) * r1
    return net, lift


def pavilion_network(scale: int = 1) -> tuple[Network, np.ndarray, str]:
    """The pavilion-2019-linear preset's shell network (scale 1: 180 nodes), its refinement with about
    ten times the strut units (scale 10), and for scale 100 the synthetic petal shell above
    (the design model caps rows and columns below 100x). Ground contact off: no peer has one."""
    import dataclasses

    from core.shell.cable_net import cable_net
    from core.shell.design import Design
    from core.shell.model import build_model
    from core.shell.pattern import strut_pattern
    from core.shell.presets import PRESETS

    if scale == 100:
        net, lift = petal_shell(100)
        return dataclasses.replace(net, ground=False), lift, "synthetic petal shell x100"
    base = dict(PRESETS["pavilion-2019-linear"])
    label = "pavilion-2019-linear"
    if scale == 10:
        rows, cols = 16, 9
        base.update(rows=rows, columns=cols, row_spacing=base["row_spacing"] * 5 / rows,
                    column_spacing=base["column_spacing"] * 3 / cols,
                    course_strut_length=base["course_strut_length"] * 3 / cols,
                    wale_strut_lengths=tuple(w * 5 / rows for w in base["wale_strut_lengths"]))
        label = "pavilion-2019-linear refined 16x9 units a petal"
    design = Design(**base)
    pattern = strut_pattern(design)
    model = build_model(pattern, cable_net(pattern, design), design)
    return dataclasses.replace(model.network, ground=False), model.perturbation, label


# generic networks beyond the design model: the kinds every form-finding text starts with
def _grid(m: int, span: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A flat square grid of m x m nodes over ``span``: (nodes, their (m, m) index, the grid's edges)."""
    g = np.linspace(0.0, span, m)
    xx, yy = np.meshgrid(g, g, indexing="ij")
    nodes = np.c_[xx.reshape(-1), yy.reshape(-1), np.zeros(m * m)]
    idx = np.arange(m * m).reshape(m, m)
    edges = np.vstack([np.c_[idx[:-1, :].reshape(-1), idx[1:, :].reshape(-1)],
                       np.c_[idx[:, :-1].reshape(-1), idx[:, 1:].reshape(-1)]])
    return nodes, idx, edges


def cable_net(m: int = 20, *, span: float = 10.0, prestress: float = 0.9, ea: float = 1.0e5,
              load: float = -50.0, rise: float = 0.0) -> tuple[Network, np.ndarray, str]:
    """A square cable net of m x m nodes, its boundary fixed, every cable drawn at ``prestress``
    times its spacing (pretensioned), a vertical load at each free node: it sags into a cushion.
    ``rise`` > 0: the boundary lies on the hyperbolic paraboloid ``z = rise u v`` (u, v from -1 to 1 across
    the span) and the net, started flat inside it, finds the saddle (a hypar net)."""
    nodes, idx, edges = _grid(m, span)
    u, v = 2.0 * nodes[:, 0] / span - 1.0, 2.0 * nodes[:, 1] / span - 1.0
    on_edge = np.isin(np.arange(m * m), np.r_[idx[0], idx[-1], idx[:, 0], idx[:, -1]])
    nodes[:, 2] = np.where(on_edge, rise * u * v, 0.0)
    edge_on_boundary = np.isin(edges, np.r_[idx[0], idx[-1], idx[:, 0], idx[:, -1]]).all(axis=1)
    edges = edges[~edge_on_boundary]
    used = np.unique(edges)  # the corners join no cable: left out
    renumber = np.full(m * m, -1)
    renumber[used] = np.arange(len(used))
    edges, nodes = renumber[edges], nodes[used]
    boundary = np.isin(used, np.r_[idx[0], idx[-1], idx[:, 0], idx[:, -1]])
    fixed = np.repeat(boundary[:, None], 3, axis=1)
    loads = np.zeros((len(nodes), 3))
    loads[~boundary, 2] = load
    rest = prestress * span / (m - 1) * np.ones(len(edges))
    net = build_network(nodes=nodes, edges=edges, is_cable=np.ones(len(edges), bool), rest_length=rest,
                        ea=np.full(len(edges), ea), fixed=fixed, loads=loads, ground=False)
    return net, np.zeros_like(nodes), f"{'hypar' if rise else 'cable'} net {m}x{m}"


def hanging_net(m: int = 20, *, span: float = 10.0, slack: float = 1.15, ea: float = 1.0e6,
                weight: float = 10.0) -> tuple[Network, np.ndarray, str]:
    """A net of m x m nodes hung from its four corners under its own weight, every cable ``slack``
    times its spacing long: it hangs as a catenary net (start flat, a small sag as perturbation)."""
    nodes, idx, edges = _grid(m, span)
    fixed = np.zeros((m * m, 3), bool)
    fixed[[idx[0, 0], idx[0, -1], idx[-1, 0], idx[-1, -1]]] = True
    loads = np.zeros((m * m, 3))
    loads[:, 2] = -weight
    rest = slack * span / (m - 1) * np.ones(len(edges))
    net = build_network(nodes=nodes, edges=edges, is_cable=np.ones(len(edges), bool), rest_length=rest,
                        ea=np.full(len(edges), ea), fixed=fixed, loads=loads, ground=False)
    r = np.hypot(nodes[:, 0] - span / 2, nodes[:, 1] - span / 2)
    lift = np.zeros_like(nodes)
    lift[:, 2] = -0.1 * span * (1.0 - (r / r.max()) ** 2)
    return net, lift, f"hanging net {m}x{m}"


def prism_tower(levels: int = 1, n: int = 3, *, radius: float = 1.0, height: float = 1.0,
                overlap: float = 0.3, ea_strut: float = 1.0e7, ea_cable: float = 1.0e5,
                prestretch: float = 0.98) -> tuple[Network, np.ndarray, str]:
    """A tower of ``levels`` twisted n-strut tensegrity prisms (each level's top ring is the next one's
    bottom), its base ring pinned. Each ring is turned by the prism's twist pi/2 - pi/n from the one
    below (Tibert and Pellegrino 2003): the vertical cable joins bottom node i to top node i, the
    strut joins it to top node i + 1; rings and verticals are cables drawn at ``prestretch`` times
    their length at the start, struts at their length over it. The solve finds the prestressed form."""
    rings = []
    for k in range(levels + 1):
        phase = k * (np.pi / 2 - np.pi / n)
        th = phase + 2 * np.pi * np.arange(n) / n
        rings.append(np.c_[radius * np.cos(th), radius * np.sin(th), np.full(n, k * height * (1 - overlap))])
    nodes = np.vstack(rings)
    struts, cables = [], []
    for k in range(levels):
        lo, hi = k * n, (k + 1) * n
        for i in range(n):
            struts.append((lo + i, hi + (i + 1) % n))
            cables.append((hi + i, hi + (i + 1) % n))  # the top ring
            cables.append((lo + i, hi + i))  # the vertical cable
            if k == 0:
                cables.append((lo + i, lo + (i + 1) % n))
    edges = np.array(struts + cables)
    is_cable = np.r_[np.zeros(len(struts), bool), np.ones(len(cables), bool)]
    length = np.linalg.norm(nodes[edges[:, 1]] - nodes[edges[:, 0]], axis=1)
    rest = np.where(is_cable, prestretch * length, length / prestretch)
    fixed = np.zeros_like(nodes, bool)
    fixed[:n] = True
    net = build_network(nodes=nodes, edges=edges, is_cable=is_cable, rest_length=rest,
                        ea=np.where(is_cable, ea_cable, ea_strut), fixed=fixed, ground=False)
    return net, np.zeros_like(nodes), f"prism tower {levels} x {n}"


GENERIC = {
    "cable-net-10": lambda: cable_net(10),
    "cable-net-30": lambda: cable_net(30),
    "cable-net-100": lambda: cable_net(100),
    "hypar-16": lambda: cable_net(16, rise=2.0),
    "hanging-net-20": lambda: hanging_net(20),
    "hanging-net-60": lambda: hanging_net(60),
    "prism-3": lambda: prism_tower(1, 3),
    "tower-10x4": lambda: prism_tower(10, 4),
    "tower-40x6": lambda: prism_tower(40, 6),
}
"""The generic family, by name: each a (network, perturbation, label)."""
