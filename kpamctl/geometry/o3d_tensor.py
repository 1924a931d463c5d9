"""open3d tensors from numpy arrays.

open3d's stubs (0.18 to 0.20) declare ``core.Tensor(np_array, dtype, device)`` with the last two
required; at run time they default to the array's dtype and the CPU. Callers go through
:func:`o3d_tensor`, so that the one place working around the stubs is here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import open3d as o3d


def o3d_tensor(a: np.ndarray) -> o3d.core.Tensor:
    """``open3d.core.Tensor(a)``: a copy of ``a``, of its dtype, on the CPU (open3d is imported
    here, when first needed: ≈ 1 s)."""
    import open3d as o3d

    return o3d.core.Tensor(a)  # type: ignore[call-overload]  # the stubs drop dtype's and device's defaults (None)
