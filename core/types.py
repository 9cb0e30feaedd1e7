"""Array shape aliases shared by every stage of the pipeline.

The aliases document the expected shape in their name; numpy does not check
shapes statically, so the front doors (``core.engine.network.build_network``) do.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
import numpy.typing as npt

FloatArray: TypeAlias = npt.NDArray[np.float64]
IntArray: TypeAlias = npt.NDArray[np.int64]
BoolArray: TypeAlias = npt.NDArray[np.bool_]

FloatNx3: TypeAlias = FloatArray
"""Node coordinates, loads or displacements, one row per node (m or N)."""
FloatM: TypeAlias = FloatArray
"""One value per member (rest length in m, stiffness EA in N, force in N)."""
IntMx2: TypeAlias = IntArray
"""Member end node indices, one row per member."""
BoolNx3: TypeAlias = BoolArray
"""Per node and axis: True where the degree of freedom is fixed."""
BoolM: TypeAlias = BoolArray
"""Per member: True for a tension-only cable, False for a strut."""

GRAVITY = 9.80665
"""Standard gravity (m/s^2) for self-weight."""
