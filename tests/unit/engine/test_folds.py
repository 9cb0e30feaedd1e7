"""A membrane that resists bending (core.engine.elements.folds), against a plate's bending energy in closed form.

- A plate of bending rigidity B bent to a cylinder of curvature kappa stores ``B kappa^2 / 2`` per
  area, and to a sphere ``B (1 + nu) kappa^2`` (Timoshenko & Woinowsky-Krieger 1959, Theory of Plates
  and Shells, sec. 11: ``(B / 2) ((k1 + k2)^2 - 2 (1 - nu) k1 k2)``). The fold stiffness
  ``B |e|^2 / (A1 + A2)`` gives the cylinder's on an equilateral mesh, in any direction (the pure
  bending that Kawabata's KES-FB2 measures B by), and the sphere's with nu = -1/3; on Triangle's
  quality meshes the cylinder's 10-18 % high at every h (the hinge's known sensitivity to irregular
  meshes): bounded here at 20 %.
- The forces against central differences of the energy, the compiled residual against the numpy
  twin, the compiled tangent against central differences of the residual, and the relaxation's mass
  bound against the Gershgorin row sums of a fold's tangent.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.engine.elements.folds import FOLD_MASS_FACTOR, fold_forces, fold_stiffness
from core.engine.mechanics import residual
from core.engine.network import NetworkError, build_network
from core.engine.tangent import Assembler, energy_state
from tests.support.meshes import fd_tangent

B = 4e-6  # N m: a knit's order (Kawabata KES-FB2)


def _folds_of(tri: np.ndarray) -> np.ndarray:
    """(a, b, c, d) for every edge two triangles share: written here, apart from the shell model's."""
    seen: dict[tuple[int, int], tuple[int, int, int]] = {}
    out = []
    for t in tri:
        for k in range(3):
            a, b, c = int(t[k]), int(t[(k + 1) % 3]), int(t[(k + 2) % 3])
            key = (min(a, b), max(a, b))
            if key in seen:
                out.append((*seen[key], c))
            else:
                seen[key] = (a, b, c)
    return np.array(out, np.int64)


def _equilateral(n: int, h: float) -> tuple[np.ndarray, np.ndarray]:
    """An n x n patch of equilateral triangles of side h."""
    xy = np.array([(i * h + (j % 2) * h / 2, j * h * math.sqrt(3) / 2) for j in range(n) for i in range(n)])
    tri = []
    for j in range(n - 1):
        for i in range(n - 1):
            p, q, r, s = j * n + i, j * n + i + 1, (j + 1) * n + i, (j + 1) * n + i + 1
            tri += [(p, q, s), (p, s, r)] if j % 2 else [(p, q, r), (q, s, r)]
    return xy, np.array(tri, np.int64)


def _area_of_folds(xy: np.ndarray, folds: np.ndarray) -> float:
    """The area the folds stand for: a third of each of their two triangles."""
    a, b, c, d = (xy[folds[:, k]] for k in range(4))

    def area(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        return 0.5 * np.abs((q[:, 0] - p[:, 0]) * (r[:, 1] - p[:, 1]) - (q[:, 1] - p[:, 1]) * (r[:, 0] - p[:, 0]))

    return float(np.sum(area(a, b, c) + area(a, b, d)) / 3)


def _energy(xy: np.ndarray, tri: np.ndarray, shape) -> float:  # type: ignore[no-untyped-def]
    folds = _folds_of(tri)
    k = fold_stiffness(xy, folds, B)
    return fold_forces(shape(xy), folds, k)[1] / _area_of_folds(xy, folds)


def _cylinder(kappa: float, angle: float):  # type: ignore[no-untyped-def]
    """The flat nodes wrapped onto a cylinder of curvature kappa curving along the direction ``angle``."""
    def shape(xy: np.ndarray) -> np.ndarray:
        s = xy @ np.array([math.cos(angle), math.sin(angle)])
        t = xy @ np.array([-math.sin(angle), math.cos(angle)])
        r = 1 / kappa
        along = r * np.sin(s / r)
        z = r * (1 - np.cos(s / r))
        return np.c_[along * math.cos(angle) - t * math.sin(angle), along * math.sin(angle) + t * math.cos(angle), z]
    return shape


@pytest.mark.parametrize("angle", [0.0, 0.3, math.pi / 2])
def test_an_equilateral_mesh_bent_to_a_cylinder_stores_a_plates_energy(angle: float) -> None:
    xy, tri = _equilateral(30, 0.01)
    kappa = 0.5  # 1/m over a 0.3 m patch: small angles
    assert _energy(xy, tri, _cylinder(kappa, angle)) == pytest.approx(B * kappa**2 / 2, rel=2e-2)


def test_an_equilateral_mesh_bent_to_a_sphere_is_a_plate_of_poisson_minus_one_third() -> None:
    xy, tri = _equilateral(30, 0.01)
    kappa = 0.5
    centre = xy.mean(axis=0)

    def sphere(p: np.ndarray) -> np.ndarray:
        d = p - centre
        rho = np.linalg.norm(d, axis=1)
        phi = rho * kappa
        scale = np.where(rho > 0, np.sin(phi) / (kappa * np.where(rho > 0, rho, 1.0)), 1.0)
        return np.c_[centre + d * scale[:, None], (1 - np.cos(phi)) / kappa]

    assert _energy(xy, tri, sphere) == pytest.approx(B * (1 - 1 / 3) * kappa**2, rel=5e-3)


def test_a_quality_mesh_bent_to_a_cylinder_within_twenty_percent() -> None:
    import triangle as tr

    box = np.array([[0, 0], [0.3, 0], [0.3, 0.2], [0, 0.2]], float)
    mesh = tr.triangulate({"vertices": box, "segments": np.array([[0, 1], [1, 2], [2, 3], [3, 0]])},
                          f"pq30a{math.sqrt(3) / 4 * 0.01**2:.15f}Q")
    xy, tri = np.asarray(mesh["vertices"], float), np.asarray(mesh["triangles"], np.int64)
    for angle in (0.0, 0.7, math.pi / 2):
        ratio = _energy(xy, tri, _cylinder(0.5, angle)) / (B * 0.25 / 2)
        assert 1.0 <= ratio <= 1.2, ratio


def _random_fold(rng: np.random.Generator):  # type: ignore[no-untyped-def]
    x = np.array([[0, 0, 0], [1, 0, 0], [0.4, 0.8, 0], [0.6, -0.7, 0]], float)
    x += 0.3 * rng.standard_normal(x.shape)
    return build_network(nodes=x, edges=[[0, 1], [0, 2], [1, 2], [0, 3], [1, 3]], is_cable=False,
                         rest_length=1.0, ea=1e-9, folds=[[0, 1, 2, 3]], fold_stiffness=1.3), x


def test_forces_tangent_and_compiled_twin_against_central_differences() -> None:
    rng = np.random.default_rng(11)
    for _ in range(10):
        net, x = _random_fold(rng)
        forces, _ = fold_forces(x, net.folds, net.fold_stiffness)
        d = rng.standard_normal(x.shape) * 1e-6
        de = fold_forces(x + d, net.folds, net.fold_stiffness)[1] - fold_forces(x - d, net.folds, net.fold_stiffness)[1]
        assert de == pytest.approx(-2 * np.sum(forces * d), rel=1e-5, abs=1e-14)
        np.testing.assert_allclose(energy_state(net, x)[2], residual(net, x)[0], atol=1e-12)
        asm = Assembler(net, np.arange(12))
        _, _, data = asm.upper(x)
        k = asm.full(data).toarray()
        np.testing.assert_allclose(k, fd_tangent(net, x, 1e-6), atol=1e-6 * np.abs(k).max())


def test_the_relaxation_mass_bound_covers_the_fold_tangent() -> None:
    rng = np.random.default_rng(5)
    for _ in range(100):
        net, x = _random_fold(rng)
        asm = Assembler(net, np.arange(12))
        _, _, data = asm.upper(x)
        rows = np.abs(asm.full(data).toarray()).sum(axis=1)
        a, b, c, d = x
        e = b - a
        le = np.linalg.norm(e)
        hc = np.linalg.norm(np.cross(e, c - a)) / le
        hd = np.linalg.norm(np.cross(e, d - a)) / le
        span = (le + max(np.linalg.norm(c - a), np.linalg.norm(c - b)) + max(np.linalg.norm(d - a),
                                                                            np.linalg.norm(d - b))) / le
        bound = FOLD_MASS_FACTOR * net.fold_stiffness[0] * ((1 / hc + 1 / hd) * span) ** 2
        assert rows.max() <= bound * (1 + 1e-6), (rows.max(), bound)


def test_folds_are_checked_naming_the_field() -> None:
    base = {"nodes": [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, -1, 0]], "edges": [[0, 1], [0, 2], [1, 3]],
            "is_cable": False, "rest_length": 1.0, "ea": 1.0}
    with pytest.raises(NetworkError, match=r"folds\[0\]\.nodes"):
        build_network(**base, folds=[[0, 1, 2, 2]], fold_stiffness=1.0)
    with pytest.raises(NetworkError, match=r"folds\[0\]\.stiffness"):
        build_network(**base, folds=[[0, 1, 2, 3]], fold_stiffness=-1.0)
    with pytest.raises(NetworkError, match="one stiffness per fold"):
        build_network(**base, folds=[[0, 1, 2, 3], [1, 0, 3, 2]], fold_stiffness=[1.0, 2.0, 3.0])
