"""The shell network, struts and cables with feet on the ground, ready to form-find.

Struts get their physical length as rest length (they push the flat membrane open: the drawn
pocket distance is length / stretch); cables keep their flat lengths; the feet are pinned on the
ground at their flat positions times ``footprint_contraction`` (or on the circle of
``footprint_radius``); the ground is a one-sided
contact; the start is the flat pattern lifted by a dome-shaped ``upward_bias``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.engine.network import Network, build_network
from core.shell.cable_net import CableNet
from core.shell.design import Design
from core.shell.pattern import StrutPattern
from core.types import GRAVITY, FloatNx3

__all__ = ["ShellModel", "shell_network"]


@dataclass(frozen=True, eq=False)
class ShellModel:
    network: Network
    perturbation: FloatNx3
    n_struts: int
    """Members 0..n_struts-1 are struts (strut k joins ends 2k, 2k+1); the rest are cables."""


def shell_network(pattern: StrutPattern, net: CableNet, design: Design) -> ShellModel:
    n_ends = len(pattern.ends)
    nodes = np.c_[pattern.ends, np.zeros(n_ends)]
    fixed = np.zeros((n_ends, 3), dtype=bool)
    fixed[pattern.feet] = True
    if design.footprint_radius is not None:
        flat = np.linalg.norm(nodes[pattern.feet, :2], axis=1)
        nodes[pattern.feet, :2] *= (design.footprint_radius / flat)[:, None]
    else:
        nodes[pattern.feet, :2] *= design.footprint_contraction
    s = pattern.n_struts
    struts = np.c_[np.arange(0, n_ends, 2), np.arange(1, n_ends, 2)]
    edges = np.vstack([struts, net.edges])
    rest = np.r_[pattern.physical_length, net.rest_length]
    ea = np.r_[np.full(s, design.strut_ea), net.ea]
    cable = np.r_[np.zeros(s, bool), np.ones(len(net.edges), bool)]
    mass = None
    if design.self_weight:
        mass = np.r_[design.strut_mass_per_length * pattern.physical_length, np.zeros(len(net.edges))]
        # membrane weight: each triangle's flat area shared by its three corners' cables
        area = _triangle_areas(pattern.ends, net.triangles)
        per_node = np.zeros(n_ends)
        for k in range(3):
            np.add.at(per_node, net.triangles[:, k], area / 3 * design.membrane_mass_per_area)
        mass_nodes = per_node
    network = build_network(nodes=nodes, edges=edges, is_cable=cable, rest_length=rest, ea=ea,
                            fixed=fixed, member_mass=mass, ground=True)
    if design.self_weight:
        loads = network.loads.copy()
        loads[:, 2] -= GRAVITY * mass_nodes
        network = Network(nodes=network.nodes, edges=network.edges, is_cable=network.is_cable,
                          rest_length=network.rest_length, ea=network.ea, fixed=network.fixed,
                          loads=loads, ground=True)
    radius = np.linalg.norm(pattern.ends, axis=1)
    r_max = float(radius.max())
    lift = np.zeros((n_ends, 3))
    lift[:, 2] = design.upward_bias * np.clip(1.0 - (radius / r_max) ** 2, 0.0, None)
    return ShellModel(network=network, perturbation=lift, n_struts=s)


def _triangle_areas(xy: np.ndarray, tri: np.ndarray) -> np.ndarray:
    a, b, c = xy[tri[:, 0]], xy[tri[:, 1]], xy[tri[:, 2]]
    return 0.5 * np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
