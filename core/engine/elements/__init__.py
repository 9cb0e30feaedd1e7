"""The engine's elements: one module each, with everything the solvers need of it side by side.

Every element module provides

- a NamedTuple bundle of its arrays (``Hinges``, ``Contacts``, ...) and ``bundle(net)``, the kernels'
  view of a :class:`core.engine.network.Network`;
- ``forces(x, bundle)``: the vectorized reference twin, (nodal forces N, energy J), for reports,
  the vectorized residual (:mod:`core.engine.mechanics`) and the tests;
- ``relax_forces(x, bundle, r, s)`` (compiled, inlined): its forces into the relaxation's residual
  ``r`` and a bound on its tangent's Gershgorin row sums into the stiffness sums ``s`` (the masses);
- ``PAIRS``: the node pairs of a row that its tangent couples, and a compiled ``*_kernel(x, bundle,
  pos, r, tangent, with_tangent)``: its forces into ``r``, its tangent block scattered into the
  upper-triangle data ``tangent`` at the positions ``pos`` (:func:`common.scatter`), its energy
  returned. The stability verdict reads the same tangent.

Members (:mod:`members`) are the exception: inlined into the relaxation's loop, with their own tangent
layout, because they are most of every network. Contacts are held as reactions in the relaxation
(``relax_react``) rather than as forces. Shared pieces live in :mod:`common` (the finite-difference
Hessian of an exact gradient, the scatter, the mass factor) and :func:`core.engine.laws.law_segment`.

Adding an element (the recipe, docs/contributing.md): its arrays and validation in
``Network``/``build_network``; a module here with the pieces above (an energy, its exact gradient,
then the Hessian analytic or by :func:`common.fd_hessian`); one line in each assembler: the
relaxation kernel (:mod:`core.engine.relax`), :data:`TANGENT` (Newton's tangent, the energy and the
stability verdict) and :data:`FORCES` (the vectorized residual); a check of its forces against central
differences of its energy, of its tangent against central differences of its forces, and of its mass
bound against the Gershgorin rows; then the warm-up network (:mod:`core.engine.warm`) gets one.
"""

from __future__ import annotations

from core.engine.elements import contacts, folds, hinges, membranes

__all__ = ["FORCES", "TANGENT"]

TANGENT = (
    (hinges, hinges.hinge_kernel, False),
    (contacts, contacts.contact_kernel, True),
    (folds, folds.fold_kernel, True),
    (membranes, membranes.membrane_kernel, False),
)
"""The elements beside the members in Newton's tangent, in assembly order: (module, kernel, whether the
kernel perturbs ``x`` for its finite differences and so gets a copy)."""
FORCES = (hinges, contacts, folds, membranes)
"""The elements beside the members in the vectorized residual, in order."""
