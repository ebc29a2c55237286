"""numpy array types used across the packages (states, masks, indices, observations)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]
ObsArray = NDArray[np.float32]
