"""Peer solvers on the same network, each given a fair setting.

Every adapter takes the network, the start perturbation, a tolerance on the relative residual
(as defined by knitshell: largest free-coordinate imbalance over the largest member force) and
a wall-clock budget, and returns the final positions. The caller measures the achieved residual
with one shared definition, so tolerances mean the same thing for everybody.
"""

from __future__ import annotations

import time
import weakref
from typing import Any

import numpy as np
import scipy.optimize as so

from core.engine.mechanics import residual
from core.engine.network import Network
from core.engine.solver import SolverOptions, solve


def knitshell(net: Network, lift: np.ndarray, tol: float, budget: float) -> tuple[np.ndarray, str]:
    res = solve(net, options=SolverOptions(tolerance=tol, perturbation=lift, compute_stability=False,
                                           max_seconds=budget, max_iterations=10**9))
    return res.nodes, res.status.value


def knitshell_dr_only(net: Network, lift: np.ndarray, tol: float, budget: float) -> tuple[np.ndarray, str]:
    res = solve(net, options=SolverOptions(tolerance=tol, perturbation=lift, compute_stability=False,
                                           max_seconds=budget, max_iterations=10**9, newton=False))
    return res.nodes, res.status.value


def _force_scale(net: Network, x: np.ndarray) -> float:
    _, _, force = residual(net, x)
    return max(float(np.abs(force).max()), float(np.abs(net.loads).max()), net.force_floor())


def scipy_lbfgs(net: Network, lift: np.ndarray, tol: float, budget: float) -> tuple[np.ndarray, str]:
    """L-BFGS-B on the total potential energy (tension-only cables), free coordinates only."""
    free = net.free.reshape(-1)
    x0 = (net.nodes + np.where(net.free, lift, 0.0)).reshape(-1)
    base = x0.copy()
    ei, ej = net.edges[:, 0], net.edges[:, 1]
    k = net.ea / net.rest_length

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        full = base.copy()
        full[free] = z
        x = full.reshape(-1, 3)
        d = x[ej] - x[ei]
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        ext = length - net.rest_length
        ext = np.where(net.is_cable & (ext < 0.0), 0.0, ext)
        energy = 0.5 * np.sum(k * ext * ext) - np.sum(net.loads * x)
        r, _, _ = residual(net, x)
        return float(energy), -r.reshape(-1)[free]

    scale = _force_scale(net, x0.reshape(-1, 3))
    t0 = time.perf_counter()
    z = x0[free]
    status = "max_iterations"
    # the gradient tolerance is absolute: re-scale it by the force scale of the current state
    while time.perf_counter() - t0 < budget:
        out = so.minimize(fun, z, jac=True, method="L-BFGS-B",
                          options=dict(gtol=tol * scale, ftol=0.0, maxiter=20000, maxcor=20))
        z = out.x
        full = base.copy()
        full[free] = z
        new_scale = _force_scale(net, full.reshape(-1, 3))
        if np.max(np.abs(out.jac)) <= tol * new_scale:
            status = "converged"
            break
        if out.nit == 0 or not np.isfinite(out.fun):
            status = "stalled: " + str(out.message)
            break
        scale = new_scale
    full = base.copy()
    full[free] = z
    return full.reshape(-1, 3), status


_DR_SETTINGS: weakref.WeakKeyDictionary[Network, dict[float, tuple[int, float, str]]] = weakref.WeakKeyDictionary()
"""The (kmax, tol1, status) that :func:`compas_dr` found per network and tolerance, for its timed runs."""


def _dr_call(net: Network, lift: np.ndarray, kmax: int, tol1: float, callback: Any = None) -> np.ndarray:
    import compas_dr.numdata as nd
    from compas_dr.solvers.dr_numpy import dr_numpy

    x0 = net.nodes + np.where(net.free, lift, 0.0)
    fixed = [int(i) for i in np.flatnonzero(net.fixed.all(axis=1))]
    m = net.n_members
    area = 1.0 / 3.14159  # compas_dr uses A = 3.14159 r^2: radius 1/sqrt(pi) gives A = 1, E = EA
    indata = nd.InputData(
        vertices=x0.tolist(), edges=[tuple(map(int, e)) for e in net.edges], fixed=fixed,
        loads=net.loads.tolist(), qpre=[0.0] * m, fpre=[0.0] * m, lpre=[0.0] * m,
        linit=net.rest_length.tolist(), E=net.ea.tolist(), radius=[float(np.sqrt(area * 3.14159) /
                                                                         np.sqrt(3.14159))] * m,
    )
    return np.asarray(dr_numpy(indata, kmax=kmax, tol1=tol1, tol2=0.0, callback=callback).xyz, float)


def _dr_settings(net: Network, lift: np.ndarray, tol: float, budget: float) -> tuple[int, float, str]:
    """The least step budget (kmax, from 2,000 up fourfold) and the loosest tolerance on its own residual
    measure (tol1, from ``tol`` x force scale down fourfold) with which one compas_dr call reaches ``tol`` on
    knitshell's measure, and the status; or the last tried, with the status it ended in."""
    x0 = net.nodes + np.where(net.free, lift, 0.0)
    kmax, tol1 = 2000, tol * _force_scale(net, x0)
    t0 = time.perf_counter()
    steps = [0]

    def count(k: int, *_: Any) -> None:
        steps[0] = k + 1

    while True:
        t_call = time.perf_counter()
        x = _dr_call(net, lift, kmax, tol1, count)
        if not np.all(np.isfinite(x)):
            return kmax, tol1, "diverged (non-finite)"
        call = time.perf_counter() - t_call
        r, _, _ = residual(net, x)
        if np.max(np.abs(r[net.free])) <= tol * _force_scale(net, x):
            return kmax, tol1, "converged"
        if time.perf_counter() - t0 + 4 * call > budget or kmax >= 2_000_000:
            return kmax, tol1, "max_iterations"
        # a call that stopped early met its own criterion (the 2-norm of every residual, against the start's
        # force scale) but not knitshell's: tighten that; one that used its budget gets four times more steps
        # (dr_numpy restarts from the input each call)
        kmax, tol1 = (kmax * 4, tol1) if steps[0] >= kmax else (kmax, tol1 / 4)


def compas_dr(net: Network, lift: np.ndarray, tol: float, budget: float) -> tuple[np.ndarray, str]:
    """compas_dr 0.3.1 dr_numpy (viscous damping, RK2). It has no tension-only members: its
    cables also push when shorter than their rest length. Its tolerance is on the 2-norm of all
    residuals (absolute). The step budget and tolerance that reach ``tol`` on knitshell's measure are found
    once per network (:func:`_dr_settings`, untimed on later calls); each call is then one compas_dr run with
    them, as a user who knew them would make."""
    found = _DR_SETTINGS.setdefault(net, {})
    if tol not in found:
        found[tol] = _dr_settings(net, lift, tol, budget)
    kmax, tol1, status = found[tol]
    return _dr_call(net, lift, kmax, tol1), status


def musclepy(net: Network, lift: np.ndarray, tol: float, budget: float) -> tuple[np.ndarray, str]:
    """MusclePy 1.1 kinetic-damping DR (Barnes) with bilinear members (cables E_c = 0).
    Its tolerance is per coordinate, relative to the loads plus an absolute floor (N)."""
    from musclepy.femodel.pyelements import PyElements
    from musclepy.femodel.pynodes import PyNodes
    from musclepy.femodel.pytruss import PyTruss
    from musclepy.solvers.dr.main import main_dynamic_relaxation
    from musclepy.solvers.dr.py_config_dr import PyConfigDR

    x0 = net.nodes + np.where(net.free, lift, 0.0)
    nodes = PyNodes(initial_coordinates=x0, dof=net.free, loads=net.loads)
    youngs = np.c_[np.where(net.is_cable, 0.0, net.ea), net.ea]  # MPa x 1 mm^2 = N
    elements = PyElements(nodes, type=np.where(net.is_cable, 1, -1), end_nodes=net.edges,
                          area=np.ones(net.n_members), youngs=youngs, free_length=net.rest_length)
    truss = PyTruss(nodes, elements)
    scale = _force_scale(net, x0)
    config = PyConfigDR(dt=0.01, max_time_step=10**7, max_ke_reset=10**7,
                        zero_residual_rtol=0.0, zero_residual_atol=tol * scale)
    t0 = time.perf_counter()
    # one call runs to its own convergence test; a 20-step probe sets the step cap that fits
    # the wall-clock budget
    probe = PyConfigDR(dt=0.01, max_time_step=20, max_ke_reset=10**7, zero_residual_rtol=0.0,
                       zero_residual_atol=tol * scale)
    main_dynamic_relaxation(truss, config=probe)
    per_step = (time.perf_counter() - t0) / 20
    config.max_time_step = max(20, int(budget / per_step))
    t0 = time.perf_counter()
    out = main_dynamic_relaxation(truss, config=config)
    x = np.asarray(out.nodes.coordinates, float)
    status = "converged" if out.is_in_equilibrium(rtol=0.0, atol=tol * scale) else (
        f"max_iterations ({config.max_time_step} steps)")
    if time.perf_counter() - t0 > budget:
        status += " (over budget)"
    return x, status


PEERS = {
    "knitshell": knitshell,
    "knitshell-dr-only": knitshell_dr_only,
    "scipy-lbfgs": scipy_lbfgs,
    "compas_dr": compas_dr,
    "musclepy": musclepy,
}
