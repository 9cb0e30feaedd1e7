"""The same network in OpenSees (openseespy), an independent finite-element program: corotational
trusses whose materials carry knitshell's member laws (physics notes: a member of rest length Lr
starting at length L0 is a ``corotTruss`` of area 1 on ``InitStrainMaterial`` with initial strain
(L0 - Lr) / L0 around a material whose stress is the member force; a knit law becomes
``ElasticMultiLinear`` on the strain axis scaled by Lr / L0, flat below zero: tension only)."""

from __future__ import annotations

from typing import Any

import numpy as np

from core.engine.network import Network


def solve_opensees(net: Network, x0: np.ndarray, loads: np.ndarray, steps: int = 20,
                   held: np.ndarray | None = None, on_ground: np.ndarray | None = None
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(positions, member forces, nodal reactions) of ``net`` started at ``x0`` under ``loads``
    applied in ``steps`` load steps. ``x0`` is an equilibrium under ``held`` (constant loads, for
    instance the self-weight a form was found under; none by default). OpenSees has no one-sided
    ground here: nodes in ``on_ground`` (those resting on it throughout) get their z held, and the
    caller checks that the ground pushes on them (positive z reaction)."""
    import openseespy.opensees as ops

    ops.wipe()
    ops.model("basic", "-ndm", 3, "-ndf", 3)
    for k, p in enumerate(x0):
        ops.node(k + 1, *map(float, p))
        fix = net.fixed[k].copy()
        if on_ground is not None and on_ground[k]:
            fix[2] = True
        if fix.any():
            ops.fix(k + 1, *[int(v) for v in fix])
    _members(ops, net, x0)
    ops.timeSeries("Constant", 2)
    ops.pattern("Plain", 2, 2)
    for k, f in enumerate(np.zeros_like(loads) if held is None else held):
        if np.any(f != 0.0):
            ops.load(k + 1, *map(float, f))
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    for k, f in enumerate(loads if held is None else loads - held):
        if np.any(f != 0.0):
            ops.load(k + 1, *map(float, f))
    _analyze(ops, steps, "UmfPack", 200)
    ops.reactions()
    n = len(x0)
    x = np.array([[ops.nodeCoord(k + 1, a) + ops.nodeDisp(k + 1, a) for a in (1, 2, 3)] for k in range(n)])
    forces = np.array([ops.basicForce(k + 1)[0] for k in range(net.n_members)])
    reactions = np.array([[ops.nodeReaction(k + 1, a) for a in (1, 2, 3)] for k in range(n)])
    ops.wipe()
    return x, forces, reactions


def _analyze(ops: Any, steps: int, system: str, iterations: int) -> None:
    """A static analysis: Newton at each of ``steps`` load steps, displacement increments to 1e-12."""
    ops.constraints("Plain")
    ops.numberer("RCM")
    ops.system(system)
    ops.test("NormDispIncr", 1e-12, iterations)
    ops.algorithm("Newton")
    ops.integrator("LoadControl", 1.0 / steps)
    ops.analysis("Static")
    if ops.analyze(steps) != 0:
        raise RuntimeError("OpenSees did not converge")


def _members(ops: Any, net: Network, x0: np.ndarray) -> None:
    """One corotational truss per member, its material carrying the member's law from ``x0``."""
    for k, (i, j) in enumerate(net.edges):
        l0 = float(np.linalg.norm(x0[j] - x0[i]))
        lr = float(net.rest_length[k])
        tag = 2 * k + 1
        if net.laws is None or net.laws.index[k, 0] < 0:
            stiff = float(net.ea[k]) * l0 / lr
            ops.uniaxialMaterial("Elastic", tag, stiff, 0.0, 0.0 if net.is_cable[k] else stiff)
        else:
            grid, force = _law_points(net.laws, k)
            strain = np.r_[-10.0, grid] * lr / l0
            ops.uniaxialMaterial("ElasticMultiLinear", tag, 0.0, "-strain", *strain, "-stress", *np.r_[0.0, force])
        ops.uniaxialMaterial("InitStrainMaterial", tag + 1, tag, (l0 - lr) / l0)
        ops.element("corotTruss", k + 1, int(i) + 1, int(j) + 1, 1.0, tag + 1)


def _law_points(laws: Any, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Member k's force against strain on the union of its tables' strains (exact: piecewise linear)."""
    grid = np.unique(np.concatenate([laws.strain[t, :laws.npts[t]] for t in laws.index[k] if t >= 0]))
    force = np.zeros_like(grid)
    for term, t in enumerate(laws.index[k]):
        if t >= 0:
            n = int(laws.npts[t])
            s, f = laws.strain[t, :n], laws.force[t, :n]
            slope = (f[-1] - f[-2]) / (s[-1] - s[-2])
            force += laws.scale[k, term] * np.where(grid > s[-1], f[-1] + slope * (grid - s[-1]), np.interp(grid, s, f))
    return grid, force


def strut_opensees(n: int, length: float, ea: float, ei: float, axial: float, lateral: float,
                   steps: int = 40) -> np.ndarray:
    """A pinned-roller strut in OpenSees' plane frame: ``n`` elastic beam-columns with the
    corotational transformation (large displacements), compressed by ``axial`` N at the roller and
    pressed by ``lateral`` N at mid-span, both applied in ``steps`` load steps. Returns the
    nodes' (x, z) positions."""
    import openseespy.opensees as ops

    ops.wipe()
    ops.model("basic", "-ndm", 2, "-ndf", 3)
    for k in range(n + 1):
        ops.node(k + 1, length * k / n, 0.0)
    ops.fix(1, 1, 1, 0)
    ops.fix(n + 1, 0, 1, 0)
    ops.geomTransf("Corotational", 1)
    for k in range(n):
        ops.element("elasticBeamColumn", k + 1, k + 1, k + 2, float(ea), 1.0, float(ei), 1)
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    ops.load(n + 1, -float(axial), 0.0, 0.0)
    ops.load(n // 2 + 1, 0.0, -float(lateral), 0.0)
    _analyze(ops, steps, "BandGeneral", 100)
    x = np.array([[ops.nodeCoord(k + 1, a) + ops.nodeDisp(k + 1, a) for a in (1, 2)] for k in range(n + 1)])
    ops.wipe()
    return x


def frame_opensees(nodes: np.ndarray, beams: list[tuple[int, int]], ea: float, ei: float, fixed: np.ndarray,
                   loads: np.ndarray, joints: list[tuple[int, int, float, np.ndarray]],
                   pins: list[tuple[int, np.ndarray]],
                   steps: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Struts as a 3D frame in OpenSees: one elastic beam-column per pair in ``beams`` (area ``ea``, both second
    moments ``ei``, E = G = 1, torsion J = ``ei``, the corotational transformation), nodes held in their
    translations where ``fixed`` (N, 3) says, the rotations free. A closed contact is a joint: a ``zeroLength``
    spring between the two nodes of each ``(i, j, k, normal)`` in ``joints``, stiff ``k`` N/m along the unit
    ``normal`` only (free to slide across it: the engine's contact along the struts' common normal, taken here from
    the start, fixed in space). Each ``(node, axis)`` in ``pins`` holds
    the strut's spin about its own axis there (a pin holds no bending: the engine's struts have no torsion dof to
    spin). ``loads`` in ``steps``. Returns the nodes' positions and the joints' compressions (N)."""
    import openseespy.opensees as ops

    ops.wipe()
    ops.model("basic", "-ndm", 3, "-ndf", 6)
    n = len(nodes)
    for k, p in enumerate(nodes):
        ops.node(k + 1, *map(float, p))
        if fixed[k].any():
            ops.fix(k + 1, *[int(v) for v in fixed[k]], 0, 0, 0)
    ops.geomTransf("Corotational", 1, 0.0, 0.0, 1.0)
    for e, (i, j) in enumerate(beams):
        ops.element("elasticBeamColumn", e + 1, int(i) + 1, int(j) + 1, float(ea), 1.0, 1.0, float(ei), float(ei),
                    float(ei), 1)
    tag = len(beams)
    ops.uniaxialMaterial("Elastic", 1, 1e9 * ei)  # the spin restraint
    for node, axis in pins:
        tag += 1
        ops.node(n + tag, *map(float, nodes[node]))
        ops.fix(n + tag, 1, 1, 1, 1, 1, 1)
        ref = np.array([0.0, 0.0, 1.0]) if abs(axis[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        ops.element("zeroLength", tag, n + tag, int(node) + 1, "-mat", 1, "-dir", 4, "-orient", *map(float, axis),
                    *map(float, np.cross(ref, axis)))
    springs = []
    for i, j, k, normal in joints:
        tag += 1
        ops.uniaxialMaterial("Elastic", tag + 1, float(k))
        ref = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        ops.element("zeroLength", tag, int(j) + 1, int(i) + 1, "-mat", tag + 1, "-dir", 1, "-orient",
                    *map(float, normal), *map(float, np.cross(normal, ref)))
        springs.append(tag)
    ops.timeSeries("Linear", 1)
    ops.pattern("Plain", 1, 1)
    for k, f in enumerate(loads):
        if np.any(f != 0.0):
            ops.load(k + 1, *map(float, f), 0.0, 0.0, 0.0)
    _analyze(ops, steps, "UmfPack", 100)
    x = np.array([[ops.nodeCoord(k + 1, a) + ops.nodeDisp(k + 1, a) for a in (1, 2, 3)] for k in range(n)])
    compression = np.array([-ops.basicForce(t)[0] for t in springs])
    ops.wipe()
    return x, compression
