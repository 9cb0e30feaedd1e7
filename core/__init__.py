"""knitshell's computation: pure functions of arrays and frozen models, no I/O, SI units.

Read in pipeline order:

- :mod:`core.engine`: a network of struts and cables -> dynamic relaxation -> Newton polish ->
  stability -> :func:`core.engine.solver`.
- :mod:`core.shell`: design -> strut pattern -> cable net -> shell network -> metrics ->
  fabrication -> :func:`core.shell.evaluation`.
- :mod:`core.knit`: the flat membrane as knit plan, knitout programs, stitch maps, assembly
  documents and geometry -> :func:`core.knit.export_files`.
- :mod:`core.explore`: campaign objectives, sampling, RBFOpt search, Pareto fronts ->
  :func:`core.explore.optimizer`.

Imports run one way: engine <- shell <- knit, and shell <- explore (``tests/unit/test_layers.py``).
"""
