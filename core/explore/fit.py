"""A form fitted to a surface (issue 36, items 3 and 4): inverse design toward a target mesh, and calibration of a
design's parameters to a 3D scan of the built shell.

Both are non-linear least squares on point-to-plane distances, solved by scipy's trust-region reflective method
(bounded Gauss-Newton: Branch, Coleman and Li 1999) with the Jacobian from the form's sensitivities
(:func:`core.explore.gradients.gradients`: one solve with the tangent at the form a parameter), so each iteration
costs one evaluation and its gradient, never finite differences of evaluations.

- **Inverse design** (:func:`fit_to_target`): the residuals are the form's membrane nodes' distances to the target
  surface, along its normal at the nearest point. The target is in the shell's frame (on the floor, the hub over
  the origin).
- **Calibration** (:func:`calibrate`): the residuals are the scan's points' distances to the form's surface (its
  cable net's triangles), along the form's normal there. The scan is in its own frame: a rigid motion (rotation
  vector and translation) is fitted with the parameters, started from the centroids' and principal axes'
  alignment refined by iterative closest points (Besl and McKay 1992, point to plane: Chen and Medioni 1992). Each
  parameter comes with its standard error from the Jacobian and the residual, ``s^2 (J^T J)^-1`` with ``s^2`` the
  residual's sum of squares over its degrees of freedom (the linearised model's covariance: Seber and Wild,
  *Nonlinear Regression*, 1989, sec. 2.1), and a 95 % interval of 1.96 of them.

Pure computation: points, triangles and designs in, arrays and numbers out (reading a PLY, OBJ or .3dm file is the
command line's).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import scipy.optimize as so
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from core.explore.gradients import GRADIENT_SOLVER, Gradients, NotDifferentiable, gradients
from core.explore.objective import apply_point, bounds_of, point_of
from core.shell.design import Design
from core.shell.evaluation import Evaluation, evaluate
from core.types import FloatArray

__all__ = ["Calibration", "Fit", "calibrate", "closest_points", "distance_to_target", "fit_to_target", "form_surface",
           "register"]

CANDIDATES = 8
"""Triangles examined for each point's nearest: those with the nearest centroids (exact among them)."""
ICP_STEPS = 30
"""Iterative-closest-point steps of the scan's first registration."""
Z95 = 1.959963984540054
"""The standard normal's two-sided 95 % quantile."""


# nearest points on a triangle mesh ---------------------------------------------------------------------------------
def closest_points(points: FloatArray, vertices: FloatArray, triangles: np.ndarray
                   ) -> tuple[FloatArray, np.ndarray, FloatArray]:
    """For each of ``points`` (k, 3): its nearest point on the mesh, that point's triangle and its barycentric
    weights (k, 3), exact (Ericson, *Real-Time Collision Detection*, 2005, sec. 5.1.5, by Voronoi regions). The
    triangles of the :data:`CANDIDATES` nearest centroids bound each point's distance ``d``; then every triangle
    whose centroid lies within ``d`` plus the largest triangle's circumradius about its centroid is examined."""
    p = np.asarray(points, dtype=float)
    tri = np.asarray(triangles, dtype=np.int64)
    a, b, c = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
    centres = (a + b + c) / 3.0
    reach = float(np.max(np.linalg.norm(np.stack([a, b, c]) - centres, axis=2)))
    tree = cKDTree(centres)
    _, cand = tree.query(p, k=min(CANDIDATES, len(tri)))
    cand = cand.reshape(len(p), -1)
    bound = np.full(len(p), np.inf)
    for j in range(cand.shape[1]):
        t = cand[:, j]
        q, _ = _closest_on_triangles(p, a[t], b[t], c[t])
        bound = np.minimum(bound, np.linalg.norm(p - q, axis=1))
    near = tree.query_ball_point(p, r=bound * (1 + 1e-12) + reach + 1e-12)
    counts = np.fromiter((len(n) for n in near), dtype=np.int64, count=len(p))
    pi = np.repeat(np.arange(len(p)), counts)
    ti = np.fromiter((t for n in near for t in n), dtype=np.int64, count=int(counts.sum()))
    q, w = _closest_on_triangles(p[pi], a[ti], b[ti], c[ti])
    d = np.einsum("ij,ij->i", p[pi] - q, p[pi] - q)
    order = np.lexsort((ti, d, pi))  # per point, nearest first (ties: the lowest triangle)
    first = order[np.r_[0, np.flatnonzero(np.diff(pi[order])) + 1]]
    return q[first], ti[first], w[first]


def _closest_on_triangles(p: FloatArray, a: FloatArray, b: FloatArray, c: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The nearest point of triangle (a_i, b_i, c_i) to p_i, and its barycentric weights, row by row."""
    def dot(u: FloatArray, v: FloatArray) -> FloatArray:
        return np.einsum("ij,ij->i", u, v)

    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp = p - b
    d3, d4 = dot(ab, bp), dot(ac, bp)
    cp = p - c
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v_in = vb / denom
        w_in = vc / denom
        w_ab = d1 / (d1 - d3)
        w_ac = d2 / (d2 - d6)
        w_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    weights = np.c_[1.0 - v_in - w_in, v_in, w_in]  # inside the face
    regions = [  # (where, weights): the vertices first, then the edges, as Ericson orders the tests
        ((d1 <= 0) & (d2 <= 0), np.c_[np.ones_like(d1), 0 * d1, 0 * d1]),
        ((d3 >= 0) & (d4 <= d3), np.c_[0 * d1, np.ones_like(d1), 0 * d1]),
        ((d6 >= 0) & (d5 <= d6), np.c_[0 * d1, 0 * d1, np.ones_like(d1)]),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), np.c_[1 - w_ab, w_ab, 0 * d1]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), np.c_[1 - w_ac, 0 * d1, w_ac]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), np.c_[0 * d1, 1 - w_bc, w_bc]),
    ]
    done = np.zeros(len(p), dtype=bool)
    for where, w in regions:
        take = where & ~done
        weights[take] = w[take]
        done |= take
    q = weights[:, :1] * a + weights[:, 1:2] * b + weights[:, 2:] * c
    return q, weights


def _normals(vertices: FloatArray, triangles: np.ndarray) -> FloatArray:
    """Unit normals of the triangles, turned upward (a shell's outside faces up)."""
    a, b, c = (vertices[triangles[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1), 1e-300)[:, None]
    return np.where(n[:, 2:] < 0.0, -n, n)


def form_surface(ev: Evaluation) -> tuple[FloatArray, np.ndarray]:
    """The form's surface: its cable net's nodes where the form put them, and the net's triangles."""
    if ev.result is None or ev.cable_net is None:
        raise NotDifferentiable("no form: evaluate the design to its form first")
    net = ev.cable_net
    return np.asarray(ev.result.nodes[:net.n_nodes], dtype=float), np.asarray(net.triangles, dtype=np.int64)


# one parameter point: its form and sensitivities, cached -------------------------------------------------------------
MERIT_PENALTY = 100.0
"""The constrained fit's weight on a constraint's violation (in its unit, ``max(1, |threshold|)``) against the mean
squared distance over its start value: a violation of 1 % outweighs the whole starting distance."""


GAIN = 1e-9
"""The constrained fit stops when its linearized program predicts a relative gain in merit below this."""


class _Invalid(Exception):
    """A trial point with no form: an invalid design, or one whose form-finding failed."""


REJECTED = 1e3
"""The residual (m) of every point at a trial with no form: the trust region rejects the step and shrinks."""


class _Forms:
    """Evaluations, and their gradients when asked for, by parameter vector (the least-squares method asks for the
    residual at every trial point and the Jacobian only at the points it accepts); the history of evaluations."""

    KEEP = 5
    """Points kept (the method asks for the residual and the Jacobian at the same point)."""

    def __init__(self, params: Mapping[str, Any], names: Sequence[str],
                 progress: Callable[[dict[str, Any]], None] | None = None, metrics: Sequence[str] = ("apex_height",)
                 ) -> None:
        from core.explore.structure_gradients import DEMANDS

        self.params, self.names, self.progress, self.metrics = dict(params), list(names), progress, list(metrics)
        self.demands = [m for m in self.metrics if m in DEMANDS]  # the structure stage's: evaluated to it
        self.metrics = [m for m in self.metrics if m not in DEMANDS]
        self._forms: dict[bytes, tuple[Design, Evaluation]] = {}
        self._grads: dict[bytes, Gradients] = {}
        self.history: list[dict[str, Any]] = []

    def form(self, p: FloatArray) -> Evaluation:
        key = np.asarray(p, dtype=float).tobytes()
        if key not in self._forms:
            point = dict(zip(self.names, (float(v) for v in p), strict=True))
            try:
                design = Design(**apply_point(self.params, point))
                ev = evaluate(design, compute="structure" if self.demands else "form", solver=GRADIENT_SOLVER)
            except ValueError as exc:  # pydantic's ValidationError is a ValueError
                raise _Invalid(str(exc).splitlines()[0]) from exc
            if ev.result is None or not ev.result.converged:
                raise _Invalid(f"the form did not converge ({ev.metrics.get('status', 'no form')})")
            _keep(self._forms, self.KEEP)
            self._forms[key] = (design, ev)
        return self._forms[key][1]

    def gradient(self, p: FloatArray) -> Gradients:
        key = np.asarray(p, dtype=float).tobytes()
        if key not in self._grads:
            ev = self.form(p)
            try:
                g = gradients(self._forms[key][0], self.names, metrics=self.metrics, evaluation=ev)
                if self.demands:
                    from core.explore.structure_gradients import structure_gradients

                    found = structure_gradients(self._forms[key][0], self.names, demands=self.demands,
                                                evaluation=ev, form=g)
                    g = replace(g, gradient={**g.gradient, **found.gradient}, metrics={**g.metrics, **found.metrics})
            except NotDifferentiable as exc:
                raise _Invalid(str(exc).splitlines()[0]) from exc
            _keep(self._grads, self.KEEP)
            self._grads[key] = g
        return self._grads[key]

    def record(self, p: FloatArray, rms: float | None, rejected: str = "") -> None:
        """One evaluation in the history (and to ``progress``, when given)."""
        entry: dict[str, Any] = {"parameters": dict(zip(self.names, map(float, p), strict=True)), "rms": rms}
        if rejected:
            entry["rejected"] = rejected
        self.history.append(entry)
        if self.progress is not None:
            self.progress(entry)


def _keep(cache: dict[bytes, Any], size: int) -> None:
    while len(cache) >= size:
        cache.pop(next(iter(cache)))


def _start(params: Mapping[str, Any], names: Sequence[str]) -> tuple[FloatArray, FloatArray, FloatArray]:
    values = point_of(params, list(names))
    if values is None:
        raise KeyError(f"no value for {', '.join(n for n in names if point_of(params, [n]) is None)} in the design")
    lo, hi = [], []
    for name in names:
        low, high, integer = bounds_of(name)
        if integer:
            raise NotDifferentiable(f"{name} is an integer parameter: it cannot be fitted by gradients")
        lo.append(low)
        hi.append(high)
    x0 = np.array([float(values[n]) for n in names])
    return x0, np.array(lo), np.array(hi)


# inverse design -------------------------------------------------------------------------------------------------------
def distance_to_target(ev: Evaluation, vertices: FloatArray, triangles: np.ndarray) -> float:
    """RMS distance (m) of the form's membrane nodes to the target surface (:func:`signed_distances`): what
    :func:`fit_to_target` minimises (for a black-box method to minimise the same)."""
    x, _ = form_surface(ev)
    tris = np.asarray(triangles, dtype=np.int64)
    q, t, _ = closest_points(x, np.asarray(vertices, dtype=float), tris)
    r, _ = signed_distances(x, q, _normals(np.asarray(vertices, dtype=float), tris)[t])
    return float(np.sqrt(np.mean(r * r)))


def signed_distances(x: FloatArray, q: FloatArray, n: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(each point's distance to its nearest point ``q`` on the surface, signed by the side of the nearest
    triangle's normal ``n`` it lies on; that distance's gradient with respect to the point, a unit vector). Where
    ``q`` lies inside a triangle this is the point-to-plane residual ``(x - q) . n`` and its gradient ``n``; where
    it lies on an edge or a vertex shared by triangles of other normals it stays continuous, where ``(x - q) . n``
    would depend on which of them the search names (a fitted form whose nodes lie over the target's vertices
    jumped by 7e-4 of its RMS between designs 1e-16 apart)."""
    d = x - q
    length = np.linalg.norm(d, axis=1)
    sign = np.where(np.einsum("ij,ij->i", d, n) >= 0.0, 1.0, -1.0)
    tiny = length <= 1e-12
    direction = np.where(tiny[:, None], n, sign[:, None] * d / np.where(tiny, 1.0, length)[:, None])
    return sign * length, direction


@dataclass(frozen=True)
class Fit:
    """A design fitted to a target surface."""

    parameters: dict[str, float]
    """The fitted values."""
    rms: float
    """Root mean square distance of the form's membrane nodes to the target, m."""
    evaluations: int
    """Form-findings it took (each with its gradient)."""
    history: list[dict[str, Any]] = field(default_factory=list)
    """Each evaluation: the parameters and the RMS distance."""
    message: str = ""

    def as_json(self) -> dict[str, Any]:
        return {"parameters": self.parameters, "rms": self.rms, "evaluations": self.evaluations,
                "history": self.history, "message": self.message}


def fit_to_target(design: Design | Mapping[str, Any], parameters: Sequence[str], target_vertices: FloatArray,
                  target_triangles: np.ndarray, *, max_evaluations: int = 30, tolerance: float = 1e-4,
                  progress: Callable[[dict[str, Any]], None] | None = None,
                  constraints: Mapping[str, Any] | None = None) -> Fit:
    """The values of ``parameters`` whose form lies nearest the target mesh (least squares of the membrane nodes'
    distances to it), from the design's own values, within the parameters' bounds. ``tolerance``: the relative
    change of the sum of squares at which the iteration stops (scipy's ``ftol``); ``progress`` is called with each
    evaluation's history entry as it is made. The gradients are computed only at the points the method accepts.

    ``constraints`` (``{"min_opening_height": [">=", 2.5], "max_strut_compression": ["<=", 5000]}``, on the form's
    continuous metrics) turn the fit into a constrained one: scipy's trust-region ``trust-constr`` on the mean
    squared distance, the constraints with their gradients (:func:`_constrained_fit`)."""
    params = design.model_dump() if isinstance(design, Design) else dict(design)
    names = list(parameters)
    x0, lo, hi = _start(params, names)
    if constraints:
        return _constrained_fit(params, names, (x0, lo, hi), target_vertices, target_triangles, constraints,
                                max_evaluations, progress)
    forms = _Forms(params, names, progress)
    verts = np.asarray(target_vertices, dtype=float)
    tris = np.asarray(target_triangles, dtype=np.int64)
    normals = _normals(verts, tris)

    def state(p: FloatArray, jacobian: bool = False) -> tuple[FloatArray, FloatArray | None]:
        x, _ = form_surface(forms.form(p))
        q, t, _ = closest_points(x, verts, tris)
        r, n = signed_distances(x, q, normals[t])
        if not jacobian:
            return r, None
        g = forms.gradient(p)
        return r, np.stack([np.einsum("ij,ij->i", g.form[name][:len(x)], n) for name in names], axis=1)

    try:
        size = len(form_surface(forms.form(x0))[0])
    except _Invalid as exc:
        raise NotDifferentiable(f"the starting design has no form: {exc}") from exc

    def residual(p: FloatArray) -> FloatArray:
        try:
            r = state(p)[0]
        except _Invalid as exc:
            forms.record(p, None, str(exc))
            return np.full(size, REJECTED)
        forms.record(p, float(np.sqrt(np.mean(r * r))))
        return r

    out = so.least_squares(residual, x0, jac=lambda p: state(p, jacobian=True)[1], bounds=(lo, hi), method="trf",
                           x_scale="jac", ftol=tolerance, xtol=1e-10, gtol=1e-12, max_nfev=max_evaluations)
    r = state(out.x)[0]
    return Fit(parameters=dict(zip(names, map(float, out.x), strict=True)), rms=float(np.sqrt(np.mean(r * r))),
               evaluations=len(forms.history), history=forms.history, message=str(out.message))


def _constrained_fit(params: dict[str, Any], names: list[str], start: tuple[FloatArray, FloatArray, FloatArray],
                     target_vertices: FloatArray, target_triangles: np.ndarray, constraints: Mapping[str, Any],
                     max_evaluations: int, progress: Callable[[dict[str, Any]], None] | None) -> Fit:
    """:func:`fit_to_target` under constraints (:class:`_ConstrainedFit`)."""
    from core.explore.objective import smooth_constraints

    limits = smooth_constraints(constraints)
    bad = [k for k in constraints if k not in limits]
    if bad:
        raise ValueError(f"constraints: {', '.join(bad)}: a constraint of a fit is [\">=\" | \"<=\", number] on a "
                         f"continuous metric of the form")
    return _ConstrainedFit(params, names, start, target_vertices, target_triangles, limits, progress
                           ).run(max_evaluations)


class _ConstrainedFit:
    """A Gauss-Newton trust region with the constraints linearized (a sequential least-squares program).

    At each accepted point the step minimises ``|r + J d|^2`` subject to ``c + C d >= 0`` (each constraint
    ``sign (m - threshold) / max(1, |threshold|)`` and its gradient), the bounds, and ``|d| <= radius`` in units of
    the parameters' start magnitudes (a small quadratic program, :func:`_step`, no evaluation). A trial is accepted
    when it lowers the merit ``ms / ms_0 + MERIT_PENALTY sum max(0, -c)`` by a share of what the linearization
    predicts, and the radius follows that share (trust-region rules); no point is evaluated twice. The answer is the
    nearest accepted point that meets every constraint (to 1e-6), else the nearest accepted."""

    def __init__(self, params: dict[str, Any], names: list[str], start: tuple[FloatArray, FloatArray, FloatArray],
                 target_vertices: FloatArray, target_triangles: np.ndarray, limits: dict[str, tuple[float, float]],
                 progress: Callable[[dict[str, Any]], None] | None) -> None:
        self.names, self.limits = names, limits
        self.x0, self.lo, self.hi = start
        self.scale = np.where(np.abs(self.x0) > 0, np.abs(self.x0), 1.0)
        self.forms = _Forms(params, names, progress, metrics=list(limits))
        self.verts = np.asarray(target_vertices, dtype=float)
        self.tris = np.asarray(target_triangles, dtype=np.int64)
        self.normals = _normals(self.verts, self.tris)
        self.units = {m: max(1.0, abs(t)) for m, (_, t) in limits.items()}
        self.done: dict[bytes, tuple[FloatArray, FloatArray] | None] = {}
        self.ms0 = 1.0

    def state(self, p: FloatArray) -> tuple[FloatArray, FloatArray] | None:
        """(the signed distances, the constraints' values) at ``p``; None when it has no form (recorded once)."""
        key = np.asarray(p, dtype=float).tobytes()
        if key not in self.done:
            try:
                ev = self.forms.form(p)
            except _Invalid as exc:
                self.forms.record(p, None, str(exc))
                self.done[key] = None
                return None
            x, _ = form_surface(ev)
            q, t, _ = closest_points(x, self.verts, self.tris)
            r, _ = signed_distances(x, q, self.normals[t])
            metrics: Mapping[str, Any] = ev.metrics
            # a demand no standing case gives (None) breaks its constraint
            c = np.array([sign * (float(metrics[m]) - thr) / self.units[m] if isinstance(metrics.get(m), int | float)
                          else -1.0 for m, (sign, thr) in self.limits.items()])
            self.forms.record(p, float(np.sqrt(np.mean(r * r))))
            self.done[key] = (r, c)
        return self.done[key]

    def linearized(self, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(J, C): the distances' and the constraints' Jacobians at ``p``, in the scaled parameters."""
        g = self.forms.gradient(p)
        x, _ = form_surface(self.forms.form(p))
        q, t, _ = closest_points(x, self.verts, self.tris)
        _, n = signed_distances(x, q, self.normals[t])
        jac = np.stack([np.einsum("ij,ij->i", g.form[name][:len(x)], n) for name in self.names], axis=1)
        jac = jac * self.scale
        cj = np.array([[sign * g.gradient[m][name] * s / self.units[m]
                        for name, s in zip(self.names, self.scale, strict=True)]
                       for m, (sign, _) in self.limits.items()])
        return jac, cj.reshape(len(self.limits), len(self.names))

    def merit(self, r: FloatArray, c: FloatArray) -> float:
        return float(np.mean(r * r)) / self.ms0 + MERIT_PENALTY * float(np.sum(np.maximum(-c, 0.0)))

    def run(self, max_evaluations: int) -> Fit:
        first = self.state(self.x0)
        if first is None:
            raise NotDifferentiable(f"the starting design has no form: {self.forms.history[-1].get('rejected', '')}")
        p, (r, c) = self.x0, first
        jac, cj = self.linearized(p)
        self.ms0 = max(float(np.mean(r * r)), 1e-300)
        radius, message = 1.0, "the budget of evaluations was spent"
        accepted = [(float(np.mean(r * r)), p, bool(np.all(c >= -1e-6)))]
        while len(self.forms.history) < max_evaluations:
            d = _step(r, jac, c, cj, (self.lo - p) / self.scale, (self.hi - p) / self.scale, radius)
            now = self.merit(r, c)
            predicted = now - self.merit(r + jac @ d, c + cj @ d)
            if predicted <= GAIN * max(now, 1e-12) or float(np.max(np.abs(d), initial=0.0)) < 1e-12:
                message = "converged: the linearized program predicts no gain"
                break
            trial = np.clip(p + d * self.scale, self.lo, self.hi)
            out = self.state(trial)
            share = -math.inf if out is None else (now - self.merit(*out)) / predicted
            if out is not None and share > 1e-4:
                p, (r, c) = trial, out
                jac, cj = self.linearized(p)
                accepted.append((float(np.mean(r * r)), p, bool(np.all(c >= -1e-6))))
            radius = min(2.0 * radius, 1e3) if share > 0.75 else radius * 0.25 if share < 0.25 else radius
            if radius < 1e-10:
                message = "converged: the trust region shrank to nothing"
                break
        ms, p, _ = min(accepted, key=lambda e: (not e[2], e[0]))
        return Fit(parameters=dict(zip(self.names, map(float, p), strict=True)), rms=math.sqrt(ms),
                   evaluations=len(self.forms.history), history=self.forms.history, message=message)


def _step(r: FloatArray, jac: FloatArray, c: FloatArray, cj: FloatArray, low: FloatArray, high: FloatArray,
          radius: float) -> FloatArray:
    """The step d minimising ``|r + J d|^2`` subject to ``c + C d >= 0``, ``low <= d <= high`` and
    ``|d|_inf <= radius`` (SLSQP on the quadratic; its infeasible linearization relaxed to the least violation)."""
    from scipy.optimize import minimize

    k = jac.shape[1]
    hess, grad = jac.T @ jac, jac.T @ r
    norm = max(float(np.trace(hess)) / k, 1e-300)
    box = [(max(a, -radius), min(b, radius)) for a, b in zip(low, high, strict=True)]
    cons = [{"type": "ineq", "fun": lambda d, i=i: c[i] + cj[i] @ d, "jac": lambda d, i=i: cj[i]}
            for i in range(len(c))]
    res = minimize(lambda d: 0.5 * (d @ hess @ d) / norm + (grad @ d) / norm, np.zeros(k),
                   jac=lambda d: (hess @ d + grad) / norm, method="SLSQP", bounds=box, constraints=cons,
                   options={"maxiter": 200, "ftol": 1e-14})
    if res.success:
        return np.asarray(res.x, dtype=float)
    # the linearized constraints cannot be met within the radius: the step of least violation
    res = minimize(lambda d: float(np.sum(np.minimum(c + cj @ d, 0.0) ** 2)), np.zeros(k), method="SLSQP", bounds=box,
                   options={"maxiter": 200, "ftol": 1e-14})
    return np.asarray(res.x, dtype=float)


# calibration ----------------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Calibration:
    """Parameters fitted to a scan, with their uncertainties."""

    parameters: dict[str, float]
    standard_error: dict[str, float]
    """One standard error of each parameter (the linearised model's), in its unit."""
    interval: dict[str, tuple[float, float]]
    """Each parameter's 95 % interval."""
    rms: float
    """Root mean square distance of the scan's points to the fitted form, m."""
    rotation: FloatArray
    """The scan's rotation into the form's frame (3 x 3)..."""
    translation: FloatArray
    """...and translation, m: a scan point s lies at rotation @ s + translation."""
    residuals: FloatArray = field(repr=False)
    """Each scan point's signed distance to the fitted form, m."""
    points: FloatArray = field(repr=False)
    """The scan's points in the form's frame."""
    evaluations: int = 0
    message: str = ""
    history: list[dict[str, Any]] = field(default_factory=list, repr=False)
    """Each evaluation: the parameters and the RMS distance."""

    def as_json(self) -> dict[str, Any]:
        return {"parameters": self.parameters, "standard_error": self.standard_error,
                "interval": {k: list(v) for k, v in self.interval.items()}, "rms": self.rms,
                "rotation": self.rotation.tolist(), "translation": self.translation.tolist(),
                "evaluations": self.evaluations, "points": int(len(self.points)), "message": self.message}


def _principal(points: FloatArray) -> FloatArray:
    """The principal axes of a point set (columns), right-handed, the last one (least spread) pointing up."""
    _, _, vt = np.linalg.svd(points - points.mean(axis=0), full_matrices=False)
    axes = vt.T
    if axes[2, 2] < 0:
        axes[:, 2] *= -1
    if np.linalg.det(axes) < 0:
        axes[:, 0] *= -1
    return axes


def register(scan: FloatArray, vertices: FloatArray, triangles: np.ndarray, steps: int = ICP_STEPS
             ) -> tuple[FloatArray, FloatArray]:
    """(rotation, translation) taking the scan onto the surface: the centroids and principal axes aligned (of the
    turns about the up axis that keep it up, the one that fits best), then point-to-plane ICP."""
    normals = _normals(vertices, triangles)
    centre_s, centre_m = scan.mean(axis=0), vertices.mean(axis=0)
    ps, pm = _principal(scan), _principal(vertices)
    best: tuple[float, FloatArray, FloatArray] | None = None
    for flip in (np.diag([1.0, 1.0, 1.0]), np.diag([-1.0, -1.0, 1.0])):
        rot = pm @ flip @ ps.T
        rot, trans = _icp(scan, vertices, triangles, normals, rot, centre_m - rot @ centre_s, steps)
        q, _, _ = closest_points(scan @ rot.T + trans, vertices, triangles)
        err = float(np.mean(np.sum((scan @ rot.T + trans - q) ** 2, axis=1)))
        if best is None or err < best[0]:
            best = (err, rot, trans)
    assert best is not None
    return best[1], best[2]


def _icp(scan: FloatArray, vertices: FloatArray, triangles: np.ndarray, normals: FloatArray, rot: FloatArray,
         trans: FloatArray, steps: int) -> tuple[FloatArray, FloatArray]:
    for _ in range(steps):
        y = scan @ rot.T + trans
        q, t, _ = closest_points(y, vertices, triangles)
        n = normals[t]
        a = np.c_[np.cross(y, n), n]  # d(n . (y - q)) / d(omega, t) for a small motion y -> y + omega x y + t
        b = -np.einsum("ij,ij->i", y - q, n)
        step = np.linalg.lstsq(a, b, rcond=None)[0]
        turn = Rotation.from_rotvec(step[:3]).as_matrix()
        rot, trans = turn @ rot, turn @ trans + step[3:]
        if np.linalg.norm(step) < 1e-10:
            break
    return rot, trans


def calibrate(design: Design | Mapping[str, Any], parameters: Sequence[str], scan: FloatArray, *,
              max_evaluations: int = 30, tolerance: float = 1e-6) -> Calibration:
    """The values of ``parameters`` (from the design's own) and the rigid motion of the scan that put the scan's
    points nearest the form's surface, with each parameter's standard error and 95 % interval (see the module)."""
    params = design.model_dump() if isinstance(design, Design) else dict(design)
    names = list(parameters)
    x0, lo, hi = _start(params, names)
    pts = np.asarray(scan, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < len(names) + 7:
        raise ValueError(f"scan: needs at least {len(names) + 7} points (x, y, z), got shape {pts.shape}")
    forms = _Forms(params, names)
    try:
        ev0 = forms.form(x0)
    except _Invalid as exc:
        raise NotDifferentiable(f"the starting design has no form: {exc}") from exc
    verts0, tris = form_surface(ev0)
    rot0, trans0 = register(pts, verts0, tris)
    npar = len(names)

    def state(z: FloatArray, jacobian: bool = False) -> tuple[FloatArray, FloatArray | None, FloatArray]:
        verts, _ = form_surface(forms.form(z[:npar]))
        turn = Rotation.from_rotvec(z[npar:npar + 3]).as_matrix()
        y = pts @ (turn @ rot0).T + (turn @ trans0 + z[npar + 3:])
        q, t, w = closest_points(y, verts, tris)
        r, n = signed_distances(y, q, _normals(verts, tris)[t])
        if not jacobian:
            return r, None, y
        g = forms.gradient(z[:npar])
        moves = [np.einsum("ij,ij->i", np.einsum("ik,ikj->ij", w, g.form[name][tris[t]]), n) for name in names]
        return r, np.c_[-np.stack(moves, axis=1), np.cross(y - z[npar + 3:], n), n], y

    def residual(z: FloatArray) -> FloatArray:
        try:
            r = state(z)[0]
        except _Invalid as exc:
            forms.record(z[:npar], None, str(exc))
            return np.full(len(pts), REJECTED)
        forms.record(z[:npar], float(np.sqrt(np.mean(r * r))))
        return r

    z0 = np.r_[x0, np.zeros(6)]
    big = np.full(6, np.inf)
    out = so.least_squares(residual, z0, jac=lambda z: state(z, jacobian=True)[1],
                           bounds=(np.r_[lo, -big], np.r_[hi, big]),
                           method="trf", x_scale="jac", ftol=tolerance, xtol=1e-12, gtol=1e-12,
                           max_nfev=max_evaluations)
    r, jac, y = state(out.x, jacobian=True)
    assert jac is not None
    dof = max(len(r) - len(out.x), 1)
    s2 = float(r @ r) / dof
    try:
        cov = s2 * np.linalg.inv(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov = np.full((len(out.x), len(out.x)), np.inf)
    se = {name: math.sqrt(max(float(cov[i, i]), 0.0)) for i, name in enumerate(names)}
    values = dict(zip(names, map(float, out.x[:npar]), strict=True))
    turn = Rotation.from_rotvec(out.x[npar:npar + 3]).as_matrix()
    return Calibration(parameters=values, standard_error=se,
                       interval={k: (values[k] - Z95 * se[k], values[k] + Z95 * se[k]) for k in names},
                       rms=float(np.sqrt(np.mean(r * r))), rotation=turn @ rot0,
                       translation=turn @ trans0 + out.x[npar + 3:], residuals=r, points=y,
                       evaluations=len(forms.history), message=str(out.message), history=forms.history)
