"""numba's ``njit`` for the render kernels, with numba's array maths loaded without SciPy's BLAS (issue 21).

The first kernel a process runs (compiled, or loaded from numba's cache) makes numba load its typing
registries, and ``numba.np.arraymath`` imports ``scipy.linalg.cython_blas`` to see whether ``np.dot``,
``@`` and ``np.linalg`` can be compiled: that import pulls in ``scipy.linalg``, 27 MB of resident memory
that ``imagetalk say`` would keep to the end. No kernel here uses them (``np.dot`` and ``@`` appear only
in plain numpy code), so numba's array maths is loaded first with that one module hidden: numba then
registers every array function but the BLAS ones. A kernel that used ``np.dot`` would fail to compile
with a typing error, not compute anything different. The frames are the same, byte for byte.
"""

from __future__ import annotations

import sys

from numba import njit

__all__ = ["njit"]

_BLAS = "scipy.linalg.cython_blas"


def _array_maths_without_blas() -> None:
    """Import ``numba.np.arraymath`` with SciPy's BLAS hidden, unless either is loaded already."""
    if "numba.np.arraymath" in sys.modules or _BLAS in sys.modules:
        return
    sys.modules[_BLAS] = None  # type: ignore[assignment]  # None in sys.modules makes its import fail
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        if sys.modules.get(_BLAS, 0) is None:
            del sys.modules[_BLAS]


_array_maths_without_blas()
