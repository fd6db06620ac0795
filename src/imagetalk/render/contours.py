"""What the mouth and the eyelid painters share: contour runs per column, coverage, sampling.

Contours (inner lips, lids) are a few vertices, corner to corner. Per output
column they become a top and a bottom line at three sub-columns, so polygon
edges can be antialiased analytically: each pixel's coverage is the overlap
of its extent with the open interval between the two contours, averaged over
the sub-columns.
"""

from __future__ import annotations

import cv2
import numpy as np

from imagetalk.render._numba import njit

__all__: list[str] = []

#: Sub-column offsets for horizontal antialiasing of contour coverage.
_SUBCOLS = np.array([-1.0 / 3.0, 0.0, 1.0 / 3.0])


@njit(cache=True, nogil=True, inline="always")
def _overlap(y, top, bot):
    """Length of ``[y - 0.5, y + 0.5]`` inside ``[top, bot]``."""
    lo = max(y - 0.5, top)
    hi = min(y + 0.5, bot)
    return hi - lo if hi > lo else 0.0


@njit(cache=True, nogil=True)
def _sample(src, x, y):
    """Bilinear sample of a uint8 RGB image at ``(x, y)``, edge pixels replicated."""
    h = src.shape[0]
    w = src.shape[1]
    x = min(max(x, 0.0), w - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    ix = int(x)
    iy = int(y)
    jx = min(ix + 1, w - 1)
    jy = min(iy + 1, h - 1)
    fx = x - ix
    fy = y - iy
    w00 = (1.0 - fx) * (1.0 - fy)
    w01 = fx * (1.0 - fy)
    w10 = (1.0 - fx) * fy
    w11 = fx * fy
    r = w00 * src[iy, ix, 0] + w01 * src[iy, jx, 0] + w10 * src[jy, ix, 0] + w11 * src[jy, jx, 0]
    g = w00 * src[iy, ix, 1] + w01 * src[iy, jx, 1] + w10 * src[jy, ix, 1] + w11 * src[jy, jx, 1]
    b = w00 * src[iy, ix, 2] + w01 * src[iy, jx, 2] + w10 * src[jy, ix, 2] + w11 * src[jy, jx, 2]
    return r, g, b



def _run(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A contour run as x-increasing, x-monotone ``(xs, ys)`` for ``np.interp``."""
    pts = points if points[-1, 0] >= points[0, 0] else points[::-1]
    xs = np.maximum.accumulate(pts[:, 0])
    return xs, pts[:, 1]


def _lines(xs: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Upper and lower contour y at three sub-columns of each column, (n, 3) each.

    Outside the corners the interval is empty (bottom = top).
    """
    ux, uy = _run(upper)
    lx, ly = _run(lower)
    sub = xs[:, None] + _SUBCOLS[None, :]
    top = np.interp(sub, ux, uy)
    bot = np.interp(sub, lx, ly)
    left = max(ux[0], lx[0])
    right = min(ux[-1], lx[-1])
    outside = (sub < left) | (sub > right)
    bot = np.where(outside, top, np.maximum(bot, top))
    return np.ascontiguousarray(top), np.ascontiguousarray(bot)



def _between(src: np.ndarray, upper: tuple[np.ndarray, np.ndarray], lower: tuple[np.ndarray, np.ndarray],
             cols: np.ndarray, ts: np.ndarray) -> np.ndarray:
    """The picture between two runs (``(xs, ys)``, x-increasing): at each of ``cols``, at each share ``ts``
    of the way from the upper run down to the lower; ``(len(ts), len(cols), 3)`` uint8, bilinear."""
    top, bot = np.interp(cols, *upper), np.interp(cols, *lower)
    ys = top[None, :] + ts[:, None] * (bot - top)[None, :]
    xs = np.broadcast_to(cols[None, :], ys.shape)
    return cv2.remap(src, xs.astype(np.float32), ys.astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE)


def _similarity(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray) -> np.ndarray:
    """The 2x3 similarity taking points ``a0, a1`` to ``b0, b1``."""
    va = a1 - a0
    vb = b1 - b0
    na = float(va @ va)
    if na < 1e-12:
        return np.array([[1.0, 0.0, b0[0] - a0[0]], [0.0, 1.0, b0[1] - a0[1]]])
    cs = float(va @ vb) / na
    sn = float(va[0] * vb[1] - va[1] * vb[0]) / na
    lin = np.array([[cs, -sn], [sn, cs]])
    return np.column_stack([lin, b0 - lin @ a0])


def _poly_mask(shape: tuple[int, int], poly: np.ndarray) -> np.ndarray:
    """Boolean mask of a polygon (antialiasing not needed for colour statistics)."""
    m = np.zeros(shape, np.uint8)
    cv2.fillPoly(m, [np.round(poly * 16).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=4)
    return m.view(bool)

