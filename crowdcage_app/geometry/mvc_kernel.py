"""The mean value coordinates of a block of points, compiled (see :mod:`.mvc`).

Import it where it is used: numba takes half a second to import.
"""

from __future__ import annotations

import math

import numba
import numpy as np


# error_model="numpy": a division by zero gives inf or NaN, which mark the point for
# the caller, instead of a check before every division (which also stops the loops
# from being vectorised).
@numba.njit(cache=True, nogil=True, error_model="numpy")
def mvc_block(p: np.ndarray, v: np.ndarray, out: np.ndarray, bad: np.ndarray) -> None:
    """Coordinates of points ``p (k, 2)`` w.r.t. polygon ``v (m, 2)`` into ``out (k, m)``.

    From direct differences, each half-angle tangent in the form whose denominator
    cannot cancel.  ``bad (k,)`` is set where that fails (on the boundary, or an
    overflow right next to it): those rows of ``out`` are garbage.
    """
    k, m = p.shape[0], v.shape[0]
    sx, sy, r, tan = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    for q in range(k):
        for i in range(m):
            sx[i] = v[i, 0] - p[q, 0]
            sy[i] = v[i, 1] - p[q, 1]
            r[i] = math.sqrt(sx[i] * sx[i] + sy[i] * sy[i])
        for i in range(m):
            j = i + 1 if i + 1 < m else 0
            det = sx[i] * sy[j] - sy[i] * sx[j]
            dot = sx[i] * sx[j] + sy[i] * sy[j]
            rr = r[i] * r[j]
            tan[i] = det / (rr + dot) if dot > 0 else (rr - dot) / det
        total, before = 0.0, tan[m - 1]
        for i in range(m):
            out[q, i] = (before + tan[i]) / r[i]
            before = tan[i]
            total += out[q, i]
        good = math.isfinite(total) and total != 0.0
        for i in range(m):
            out[q, i] /= total
            good = good and math.isfinite(out[q, i])
        bad[q] = not good
