"""One talking-face frame: mesh warp, then the mouth interior and the eyelids painted in.

:class:`FaceRenderer` is built once per face from plain arrays and then turns
posed vertex positions (source pixels) into frames at the output size:

1. :class:`~imagetalk.render.warp.MeshWarper` warps the neutral image; only
   the dirty box is recomputed and everything outside it is bit-identical to
   the (resized) source.
2. **Mouth.** Where the inner lip contour is open, the region between the inner
   lips is painted: a dark cavity shaded toward its back, upper teeth that ride
   on the upper lip, lower teeth on the lower lip (both showing more as the
   mouth opens), and a tongue for open vowels. Colours come from the face's
   own lips and skin. If the source mouth is already open (teeth in a smile),
   its interior is split at its darkest row: the upper part is carried with the
   upper lip and the lower part with the lower lip, unstretched; the cavity
   shows in between.
3. **Eyelids** (paper §5.4 and its future work). A blink moves the upper lid
   vertices down. The warp stretches the lid skin above them down with it,
   and this module covers, instead of squashing, the eye: inside the current
   opening the eyeball is shown at its neutral place (moved only with the eye
   corners), so the lid slides over the iris. The lid's own margin (lashes,
   lid edge) is carried down with the lid, and a soft lash line is drawn at
   the moving edge. At full blink the eye region is lid skin only.

All per-pixel work runs in numba kernels over small boxes (the mouth's and each
eye's), with per-column lip and lid lines computed in numpy from a few
vertices. Polygon edges are antialiased analytically: each pixel's coverage
is the overlap of its extent with the open interval between the two contours,
averaged over three sub-columns.

Coordinates follow :mod:`imagetalk.render.warp`: pixel centres at integers;
output pixels relate to source pixels by ``(v + 0.5) * scale - 0.5``.
Colours are in the image's channel order (the project's frames are RGB).
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numba import njit

from imagetalk.render.warp import MeshWarper

__all__ = ["FaceRenderer", "warm_up"]

#: Sub-column offsets for horizontal antialiasing of contour coverage.
_SUBCOLS = np.array([-1.0 / 3.0, 0.0, 1.0 / 3.0])
#: A warm off-white (RGB) for teeth in a well-lit face; scaled by skin brightness.
_TEETH_RGB = np.array([240.0, 233.0, 216.0])
#: Tongue hue (RGB) mixed into the lip colour.
_TONGUE_RGB = np.array([196.0, 96.0, 98.0])
#: Tooth boundaries across the mouth (u in [-1, 1]), central incisors widest.
_UPPER_GAPS = np.array([0.0, 0.25, 0.46, 0.63, 0.77, 0.88])
_LOWER_GAPS = np.array([0.0, 0.14, 0.28, 0.42, 0.56, 0.7, 0.82])


# --------------------------------------------------------------------------- numba kernels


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


@njit(cache=True, nogil=True)
def _paint_mouth(out, x0, y0, y1, top3, bot3, u, hu, hl, ht, lit_u, lit_l,
                 cavity, teeth, tongue, vis, src, carry, sx, su, sl, inv_sy, split, hs):
    """Paint the open mouth into ``out`` over columns ``x0 .. x0 + len(u)``, in place.

    Per column ``c``: ``top3[c]``/``bot3[c]`` are the upper and lower inner
    lip lines at three sub-columns (frame px); ``u`` the position across the
    mouth in [-1, 1]; ``hu``/``hl``/``ht`` the visible heights of upper teeth,
    lower teeth and tongue; ``lit_u``/``lit_l`` teeth brightness (tooth gaps,
    corner shadow). With ``carry`` the source's own interior is used instead
    of synthetic teeth: source column ``sx``, source lip lines ``su``/``sl``,
    source interior height ``hs`` in frame px, split fraction ``split``.
    """
    h = out.shape[0]
    for c in range(u.shape[0]):
        t0 = top3[c, 0]
        t1 = top3[c, 1]
        t2 = top3[c, 2]
        b0 = bot3[c, 0]
        b1 = bot3[c, 1]
        b2 = bot3[c, 2]
        if b0 <= t0 and b1 <= t1 and b2 <= t2:
            continue
        ylo = max(int(np.floor(min(t0, min(t1, t2)) - 0.5)), y0, 0)
        yhi = min(int(np.ceil(max(b0, max(b1, b2)) + 0.5)), y1 - 1, h - 1)
        x = x0 + c
        top = t1
        height = b1 - t1
        uu = u[c] * u[c]
        for y in range(ylo, yhi + 1):
            cov = (_overlap(y, t0, b0) + _overlap(y, t1, b1) + _overlap(y, t2, b2)) * (1.0 / 3.0)
            if cov <= 0.0:
                continue
            a = y - top  # below the upper lip
            b = b1 - y  # above the lower lip
            t = min(max(a / height, 0.0), 1.0) if height > 1e-3 else 0.5
            # Cavity: the back of the mouth gets the least light, and the
            # upper lip shadows what is right under it.
            depth = (1.0 - (2.0 * t - 1.0) ** 2) * (1.0 - 0.6 * uu)
            shade = (1.0 - 0.45 * depth) * (1.0 - 0.3 * np.exp(-max(a, 0.0) / max(0.15 * height, 0.7)))
            r = cavity[0] * shade
            g = cavity[1] * shade
            bl = cavity[2] * shade
            if ht[c] > 0.0:
                al = min(max(ht[c] - b + 0.5, 0.0), 1.0)
                if al > 0.0:
                    # The tongue's top catches light; its root is in shadow.
                    lit = 0.55 + 0.45 * min(max(b / ht[c], 0.0), 1.0) * (1.0 - 0.5 * uu)
                    r += (tongue[0] * lit - r) * al
                    g += (tongue[1] * lit - g) * al
                    bl += (tongue[2] * lit - bl) * al
            if hl[c] > 0.0:
                al = min(max(hl[c] - b + 0.5, 0.0), 1.0) * vis
                if al > 0.0:
                    lit = lit_l[c] * (0.7 + 0.3 * min(max(b / hl[c], 0.0), 1.0))
                    r += (teeth[0] * lit - r) * al
                    g += (teeth[1] * lit - g) * al
                    bl += (teeth[2] * lit - bl) * al
            if hu[c] > 0.0:
                al = min(max(hu[c] - a + 0.5, 0.0), 1.0) * vis
                if al > 0.0:
                    lit = lit_u[c] * (0.78 + 0.22 * min(max(a / (0.35 * hu[c]), 0.0), 1.0))
                    r += (teeth[0] * lit - r) * al
                    g += (teeth[1] * lit - g) * al
                    bl += (teeth[2] * lit - bl) * al
            if carry:
                hsc = hs[c]
                if t <= split:
                    al = min(max(split * hsc - a + 0.5, 0.0), 1.0)
                    if al > 0.0:
                        pr, pg, pb = _sample(src, sx[c], su[c] + max(a, 0.0) * inv_sy)
                        r += (pr - r) * al
                        g += (pg - g) * al
                        bl += (pb - bl) * al
                else:
                    al = min(max((1.0 - split) * hsc - b + 0.5, 0.0), 1.0)
                    if al > 0.0:
                        pr, pg, pb = _sample(src, sx[c], sl[c] - max(b, 0.0) * inv_sy)
                        r += (pr - r) * al
                        g += (pg - g) * al
                        bl += (pb - bl) * al
            px = out[y, x]
            px[0] = np.uint8(min(max(px[0] + (r - px[0]) * cov + 0.5, 0.0), 255.0))
            px[1] = np.uint8(min(max(px[1] + (g - px[1]) * cov + 0.5, 0.0), 255.0))
            px[2] = np.uint8(min(max(px[2] + (bl - px[2]) * cov + 0.5, 0.0), 255.0))


@njit(cache=True, nogil=True)
def _paint_eye(out, x0, y0, y1, lid3, top3, bot3, top, d, m, band, lash_w, lash, lash_a, src):
    """Cover the eye with the lid over columns ``x0 .. x0 + len(top)``, in place.

    Per column, at three sub-columns: ``lid3`` the warped upper lid line,
    ``top3`` the lid edge drawn (at or below ``lid3``: it snaps shut near full
    closure), ``bot3`` the lower lid; ``top`` the drawn edge at the column
    centre; ``d`` how far the edge is below its neutral place (frame px).
    ``m`` is the 2x3 affine from frame pixels to neutral source pixels of the
    eyeball. Between ``lid3`` and ``top3`` lid skin is drawn (the source lid
    shifted down by ``d``); below ``top3`` the eyeball at its neutral place,
    with the lid margin (``band`` px: lashes, lid edge) carried down with the
    lid; a soft lash line of width ``lash_w``, colour ``lash`` and strength
    ``lash_a`` at the edge.
    """
    h = out.shape[0]
    m00 = m[0, 0]
    m01 = m[0, 1]
    m02 = m[0, 2]
    m10 = m[1, 0]
    m11 = m[1, 1]
    m12 = m[1, 2]
    reach = 2.5 * lash_w
    for c in range(top.shape[0]):
        dc = d[c]
        if dc <= 0.02:
            continue
        x = x0 + c
        tc = top[c]
        ylo = max(int(np.floor(min(tc - reach, min(lid3[c, 0], min(lid3[c, 1], lid3[c, 2])) - 0.5))), y0, 0)
        yhi = min(int(np.ceil(max(tc + max(reach, band), max(bot3[c, 0], max(bot3[c, 1], bot3[c, 2])) + 0.5))),
                  y1 - 1, h - 1)
        ramp_band = min(dc / band, 1.0)
        ramp_lash = lash_a * min(dc / (2.0 * lash_w), 1.0)
        for y in range(ylo, yhi + 1):
            px = out[y, x]
            r = float(px[0])
            g = float(px[1])
            bl = float(px[2])
            cov_lid = 0.0
            cov_eye = 0.0
            for k in range(3):
                cov_lid += _overlap(y, lid3[c, k], top3[c, k])
                cov_eye += _overlap(y, top3[c, k], bot3[c, k])
            # Soft top edge: the painted lid fades into the warped skin above it.
            cov_lid *= (1.0 / 3.0) * min(max((y - lid3[c, 1] + 0.5) / 2.5, 0.0), 1.0)
            cov_eye *= 1.0 / 3.0
            s = y - tc
            if cov_lid > 0.0 or cov_eye > 0.0 or 0.0 <= s < band:
                ex = m00 * x + m01 * y + m02
                ey = m10 * x + m11 * y + m12
                # The lid: source skin and margin right above the eye, shifted down.
                mr, mg, mb = _sample(src, ex - m01 * dc, ey - m11 * dc)
                if cov_lid > 0.0:
                    r += (mr - r) * cov_lid
                    g += (mg - g) * cov_lid
                    bl += (mb - bl) * cov_lid
                if cov_eye > 0.0:
                    er, eg, eb = _sample(src, ex, ey)
                    r += (er - r) * cov_eye
                    g += (eg - g) * cov_eye
                    bl += (eb - bl) * cov_eye
                if s < band:
                    # The lid margin (lashes, lid line) rides on the lid edge.
                    k = 1.0 - max(s, 0.0) / band
                    k = k * k * (3.0 - 2.0 * k) * ramp_band
                    r += (mr - r) * k
                    g += (mg - g) * k
                    bl += (mb - bl) * k
            if ramp_lash > 0.0 and -reach < s < reach:
                q = s / lash_w
                k = ramp_lash * np.exp(-q * q)
                r += (lash[0] - r) * k
                g += (lash[1] - g) * k
                bl += (lash[2] - bl) * k
            px[0] = np.uint8(min(max(r + 0.5, 0.0), 255.0))
            px[1] = np.uint8(min(max(g + 0.5, 0.0), 255.0))
            px[2] = np.uint8(min(max(bl + 0.5, 0.0), 255.0))


# --------------------------------------------------------------------------- helpers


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


def _gaps(u: np.ndarray, bounds: np.ndarray, width: float) -> np.ndarray:
    """Brightness across the teeth: dark seams between teeth, shadow toward the corners."""
    d = np.abs(np.abs(u)[:, None] - bounds[None, :]).min(axis=1)
    seam = 1.0 - 0.3 * np.exp(-((d / max(width, 1e-3)) ** 2))
    return seam * (1.0 - 0.45 * u**2)


def _smooth_run(points: np.ndarray, per_segment: int = 6) -> np.ndarray:
    """A Catmull-Rom curve through a contour run, ``per_segment`` points per segment."""
    p = np.concatenate([points[:1] * 2 - points[1:2], points, points[-1:] * 2 - points[-2:-1]])
    t = np.linspace(0.0, 1.0, per_segment, endpoint=False)[:, None]
    t2, t3 = t * t, t * t * t
    segs = []
    for i in range(1, len(p) - 2):
        p0, p1, p2, p3 = p[i - 1], p[i], p[i + 1], p[i + 2]
        segs.append(0.5 * (2 * p1 + (p2 - p0) * t + (2 * p0 - 5 * p1 + 4 * p2 - p3) * t2
                           + (3 * p1 - p0 - 3 * p2 + p3) * t3))
    segs.append(points[-1:])
    return np.concatenate(segs)


def _mean_gap(vertices: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> float:
    """Mean distance between the middle three upper/lower inner lip vertex pairs, in px."""
    mid = len(upper) // 2
    sel = slice(max(mid - 1, 1), min(mid + 2, len(upper) - 1))
    return float(np.mean(vertices[lower[sel], 1] - vertices[upper[sel], 1]))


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


# --------------------------------------------------------------------------- public class


class FaceRenderer:
    """Frames of one face: warp, mouth interior, eyelids.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        The neutral face (RGB).
    vertices_px : (V, 2) float array
        Neutral vertex positions in source pixels.
    triangles : (T, 3) int array
        Mesh triangles (vertex indices).
    inner_lip_upper, inner_lip_lower : sequence of int
        Inner lip contour vertices, corner to corner (corners shared).
    outer_lip_upper, outer_lip_lower : sequence of int
        Outer lip contour vertices, corner to corner (corners shared).
    eyes : sequence of (upper, lower) pairs of sequences of int
        Upper and lower lid contours of each eye, corner to corner (corners shared).
    output_size : (int, int), optional
        ``(width, height)`` of the frames; defaults to the image size.

    Attributes
    ----------
    last_box : tuple of int or None
        Half-open ``(x0, y0, x1, y1)`` box the last frame changed (output px);
        outside it the frame is bit-identical to :attr:`base`.
    opening : float
        Mouth opening of the last frame relative to the neutral, as a fraction
        of the neutral outer lip height (0 when not wider than the neutral).

    Notes
    -----
    Not thread safe (buffers are reused). Build one per face per thread.
    """

    def __init__(
        self,
        image: np.ndarray,
        vertices_px: np.ndarray,
        triangles: np.ndarray,
        *,
        inner_lip_upper: Sequence[int],
        inner_lip_lower: Sequence[int],
        outer_lip_upper: Sequence[int],
        outer_lip_lower: Sequence[int],
        eyes: Sequence[tuple[Sequence[int], Sequence[int]]] = (),
        output_size: tuple[int, int] | None = None,
    ) -> None:
        self._warper = MeshWarper(image, vertices_px, triangles, output_size=output_size)
        self._src = np.ascontiguousarray(image)
        h, w = self._src.shape[:2]
        ow, oh = self._warper.output_size
        self._scale = np.array([ow / w, oh / h])
        self._neutral = np.asarray(vertices_px, np.float64).reshape(-1, 2).copy()
        self._iu = np.asarray(inner_lip_upper, np.int64)
        self._il = np.asarray(inner_lip_lower, np.int64)
        self._ou = np.asarray(outer_lip_upper, np.int64)
        self._ol = np.asarray(outer_lip_lower, np.int64)
        self._eyes = [(np.asarray(u, np.int64), np.asarray(lo, np.int64)) for u, lo in eyes]
        self._mouth_ids = np.unique(np.concatenate([self._iu, self._il]))
        self.last_box: tuple[int, int, int, int] | None = None
        self.opening = 0.0
        self._init_mouth()
        self._init_eyes()

    # ----------------------------------------------------------------- set-up (once per face)

    def _init_mouth(self) -> None:
        src, v = self._src, self._neutral
        outer = np.concatenate([v[self._ou], v[self._ol][-2:0:-1]])
        inner = np.concatenate([v[self._iu], v[self._il][-2:0:-1]])
        self._mouth_height = max(float(np.ptp(outer[:, 1])), 1.0)
        self._neutral_gap = max(_mean_gap(v, self._iu, self._il), 0.0)

        # Colours from the face: lips (outer minus inner polygon) and the skin around them.
        margin = int(max(2, 0.3 * np.ptp(outer[:, 0])))
        x0 = max(int(outer[:, 0].min()) - margin, 0)
        y0 = max(int(outer[:, 1].min()) - margin, 0)
        x1 = min(int(outer[:, 0].max()) + margin + 1, src.shape[1])
        y1 = min(int(outer[:, 1].max()) + margin + 1, src.shape[0])
        lip = np.array([150.0, 80.0, 80.0])
        skin_lum = 160.0
        if x1 > x0 + 2 and y1 > y0 + 2:
            region = src[y0:y1, x0:x1].astype(np.float64)
            m_out = _poly_mask(region.shape[:2], outer - (x0, y0))
            m_in = _poly_mask(region.shape[:2], inner - (x0, y0))
            lips = m_out & ~m_in
            if lips.sum() > 4:
                lip = np.median(region[lips], axis=0)
            ring = ~cv2.dilate(m_out.view(np.uint8), np.ones((5, 5), np.uint8)).view(bool)
            if ring.any():
                skin_lum = float(np.median(region[ring].mean(axis=1)))
        grey = float(lip.mean())
        self._cavity = np.clip((0.75 * lip + 0.25 * grey) * 0.3, 8.0, 90.0)
        self._teeth = _TEETH_RGB * float(np.clip(0.5 + skin_lum / 255.0 * 0.6, 0.5, 1.0))
        self._tongue = np.clip((0.55 * lip + 0.45 * _TONGUE_RGB) * 0.72, 0.0, 255.0)

        # An open source mouth: where to split its interior into an upper part
        # (riding on the upper lip) and a lower part (on the lower lip). The
        # darkest row between the teeth, when there is one, hides the seam.
        self._carry = False
        self._split = 0.5
        src_area = 0.5 * abs(float(np.dot(inner[:, 0], np.roll(inner[:, 1], -1))
                                   - np.dot(inner[:, 1], np.roll(inner[:, 0], -1))))
        if self._neutral_gap > 1.0 and src_area > 4.0:
            self._carry = True
            ux, uy = _run(v[self._iu])
            lx, ly = _run(v[self._il])
            left, right = max(ux[0], lx[0]), min(ux[-1], lx[-1])
            mid, half = 0.5 * (left + right), 0.5 * (right - left)
            cols = np.arange(np.ceil(mid - 0.6 * half), np.floor(mid + 0.6 * half) + 1)
            if cols.size:
                ts = np.linspace(0.1, 0.9, 17)
                top = np.interp(cols, ux, uy)
                bot = np.interp(cols, lx, ly)
                ys = top[None, :] + ts[:, None] * (bot - top)[None, :]
                xs = np.broadcast_to(cols[None, :], ys.shape)
                lum = cv2.remap(src, xs.astype(np.float32), ys.astype(np.float32), cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_REPLICATE).astype(np.float64).mean(axis=2).mean(axis=1)
                # A dark row in the middle third, brighter (teeth) on both sides.
                mid_rows = (ts >= 0.3) & (ts <= 0.7)
                k = int(np.flatnonzero(mid_rows)[np.argmin(lum[mid_rows])])
                if lum[k] < 0.85 * min(lum[:k].max(), lum[k + 1:].max()):
                    self._split = float(ts[k])

    def _init_eyes(self) -> None:
        src, v = self._src, self._neutral
        self._eye_info = []
        for upper, lower in self._eyes:
            pts = v[upper]
            width = float(np.hypot(*(pts[-1] - pts[0])))
            # Lash colour: the darkest pixels along and just above the upper lid.
            ux, uy = _run(pts)
            xs = np.linspace(ux[0], ux[-1], 24)[3:-3]
            band = max(1.0, 0.04 * width)
            offs = np.linspace(-2.0 * band, 0.5 * band, 6)
            ys = np.interp(xs, ux, uy)[None, :] + offs[:, None]
            xx = np.broadcast_to(xs[None, :], ys.shape)
            vals = cv2.remap(src, xx.astype(np.float32), ys.astype(np.float32), cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3).astype(np.float64)
            lum = vals.mean(axis=1)
            dark = vals[lum <= np.quantile(lum, 0.2)]
            lash = dark.mean(axis=0) if len(dark) else np.array([40.0, 30.0, 30.0])
            # The lash line must be darker than the lid skin to read as a line.
            skin = np.median(vals, axis=0)
            lash = np.minimum(lash, 0.55 * skin)
            lower_pts = v[lower]
            top, bot = self._eye_extent(pts, lower_pts, width)
            self._eye_info.append({"width": width, "lash": lash, "top": top, "bot": bot})

    def _eye_extent(self, upper: np.ndarray, lower: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
        """Where the drawn eye is in the source: per column, its top and bottom (source px).

        Fitted lid vertices are few and often inside the drawn eye (cartoons,
        paintings). A closing lid must cover all of it, so the eye is grown
        from the mask's eye opening through pixels unlike the skin under the
        eye, a limited distance up, down and beyond the corners.
        Returns two (n, 2) runs ``(x, y)``, left to right.
        """
        # uint8, converted per column: a float copy of a 4096 px picture would cost 200 MB.
        src = self._src
        hh, ww = src.shape[:2]
        ux, uy = _run(upper)
        lx, ly = _run(lower)
        left, right = ux[0], ux[-1]
        cols = np.arange(int(np.floor(left - 0.15 * width)), int(np.ceil(right + 0.15 * width)) + 1)
        cols = cols[(cols >= 0) & (cols < ww)]
        # Skin reference: a band under the eye's middle.
        mid = (ux[0] + ux[-1]) / 2
        bx0, bx1 = int(max(mid - 0.25 * width, 0)), int(min(mid + 0.25 * width, ww - 1)) + 1
        by0 = int(min(max(ly.max() + 0.15 * width, 0), hh - 1))
        by1 = int(min(max(ly.max() + 0.35 * width, by0 + 1), hh))
        skin_px = src[by0:by1, bx0:bx1].reshape(-1, 3).astype(np.float32)
        skin = (np.median(skin_px, axis=0) if len(skin_px) else
                src[int(ly.max()), int(mid)].astype(np.float32))
        spread = float(np.median(np.abs(skin_px - skin).sum(axis=1))) if len(skin_px) else 0.0
        thr = max(60.0, 5.0 * spread)
        up_lim, down_lim = 0.15 * width, 0.08 * width
        tops, bots = [], []
        for x in cols:
            xc = min(max(float(x), left), right)
            yu = float(np.interp(xc, ux, uy))
            yl = float(np.interp(xc, lx, ly))
            y_mid = int(round((yu + yl) / 2))
            t, b = yu, yl
            column = src[:, x].astype(np.float32)
            far = np.abs(column - skin).sum(axis=1) > thr
            y = min(int(np.floor(yu)), hh - 1)
            while y > max(yu - up_lim, 0) and (far[y] or (y > 0 and far[y - 1])):
                y -= 1
            t = min(t, y + 0.5)
            y = max(int(np.ceil(yl)), 0)
            while y < min(yl + down_lim, hh - 1) and (far[y] or (y + 1 < hh and far[y + 1])):
                y += 1
            b = max(b, y - 0.5)
            # Beyond the corners only what is unlike skin at the corner row counts.
            if (x < left or x > right) and not far[min(max(y_mid, 0), hh - 1)]:
                t = b = yu
            tops.append(t)
            bots.append(b)
        top = np.column_stack([cols, tops]).astype(np.float64)
        bot = np.column_stack([cols, bots]).astype(np.float64)
        # A smooth lid edge: fill notches (min/max filter), then average.
        k = max(3, int(0.15 * width) | 1)
        kern = np.ones((1, k), np.uint8)
        t = cv2.erode(top[:, 1][None, :].astype(np.float32), kern, borderType=cv2.BORDER_REPLICATE)
        b = cv2.dilate(bot[:, 1][None, :].astype(np.float32), kern, borderType=cv2.BORDER_REPLICATE)
        top[:, 1] = np.minimum(top[:, 1], cv2.blur(t, (k, 1), borderType=cv2.BORDER_REPLICATE).ravel())
        bot[:, 1] = np.maximum(bot[:, 1], cv2.blur(b, (k, 1), borderType=cv2.BORDER_REPLICATE).ravel())
        return top, bot

    # ----------------------------------------------------------------- API

    @property
    def output_size(self) -> tuple[int, int]:
        """``(width, height)`` of the frames."""
        return self._warper.output_size

    @property
    def base(self) -> np.ndarray:
        """The static frame (the source or its cached resize), read-only."""
        return self._warper.base

    def to_output(self, vertices_px: np.ndarray) -> np.ndarray:
        """Source-pixel positions to output pixels: ``(v + 0.5) * scale - 0.5``."""
        return (np.asarray(vertices_px, np.float64) + 0.5) * self._scale - 0.5

    def render(self, vertices_px: np.ndarray, out: np.ndarray | None = None,
               incremental: bool = False) -> np.ndarray:
        """The frame with the mesh at ``vertices_px``.

        Parameters
        ----------
        vertices_px : (V, 2) float array
            Posed vertex positions in source pixels.
        out : (h, w, 3) uint8 array, optional
            C-contiguous buffer to write; a new array if None.
        incremental : bool, optional
            Only with ``out``: promise that ``out`` still holds this renderer's
            previous frame, unchanged. Then only the previous and the new dirty
            box are rewritten.

        Returns
        -------
        (h, w, 3) uint8 array
            Outside :attr:`last_box` bit-identical to :attr:`base`.
        """
        v = np.asarray(vertices_px, np.float64).reshape(-1, 2)
        vo = self.to_output(v)
        frame = self._warper.warp(vo, out=out, incremental=incremental)
        box = self._warper.last_box
        self.last_box = box
        self.opening = 0.0
        if box is None:
            return frame
        self._mouth(frame, v, vo, box)
        for index in range(len(self._eyes)):
            self._eye(frame, index, v, vo, box)
        return frame

    # ----------------------------------------------------------------- per frame

    def _mouth(self, frame: np.ndarray, v: np.ndarray, vo: np.ndarray, box: tuple[int, int, int, int]) -> None:
        ids = self._mouth_ids
        if not (np.abs(vo[ids] - self._warper.neutral_target_px[ids]) > 1e-6).any():
            return
        up, lo = vo[self._iu], vo[self._il]
        gap = _mean_gap(v, self._iu, self._il)
        self.opening = opening = max(gap - self._neutral_gap, 0.0) / self._mouth_height
        if not self._carry and gap * self._scale[1] < 0.3:
            return
        xmin = min(up[:, 0].min(), lo[:, 0].min())
        xmax = max(up[:, 0].max(), lo[:, 0].max())
        x0 = max(int(np.floor(xmin)) - 1, box[0])
        x1 = min(int(np.ceil(xmax)) + 2, box[2])
        y0 = max(int(np.floor(min(up[:, 1].min(), lo[:, 1].min()))) - 1, box[1])
        y1 = min(int(np.ceil(max(up[:, 1].max(), lo[:, 1].max()))) + 2, box[3])
        if x1 <= x0 or y1 <= y0:
            return
        xs = np.arange(x0, x1, dtype=np.float64)
        top3, bot3 = _lines(xs, up, lo)
        ux, _ = _run(up)
        left, right = ux[0], ux[-1]
        half = max(0.5 * (right - left), 1e-3)
        u = np.clip((xs - 0.5 * (left + right)) / half, -1.0, 1.0)
        arch = np.sqrt(1.0 - u**2)
        height = np.maximum(bot3[:, 1] - top3[:, 1], 0.0)
        width = 2.0 * half
        # Synthetic interior: teeth grow into view as the jaw drops (upper teeth
        # show first), the tongue rises into view for open vowels.
        hu = width * 0.11 * min(1.0, 0.35 + 1.6 * opening) * arch
        hu = np.minimum(hu, 0.62 * height)
        hl = width * 0.075 * min(1.0, 1.6 * opening) * arch
        hl = np.minimum(hl, 0.3 * height)
        tongue = float(np.clip((opening - 0.2) / 0.35, 0.0, 1.0))
        ht = 0.38 * height * tongue * np.sqrt(arch)
        vis = float(np.clip(opening * 5.0, 0.0, 1.0))
        lit_u = _gaps(u, _UPPER_GAPS, 0.02)
        lit_l = _gaps(u, _LOWER_GAPS, 0.02)
        zero = np.zeros(1)
        if self._carry:
            # The source's own interior, split: its upper part rides on the upper
            # lip, its lower part on the lower lip, over the synthetic interior.
            sv = self._neutral
            sux, suy = _run(sv[self._iu])
            slx, sly = _run(sv[self._il])
            fux, _ = _run(up)
            flx, _ = _run(lo)
            sx = 0.5 * (np.interp(xs, fux, sux) + np.interp(xs, flx, slx))
            su = np.interp(sx, sux, suy)
            sl = np.interp(sx, slx, sly)
            hs = np.maximum(sl - su, 0.0) * self._scale[1]
            # Synthetic teeth start below what the carried source already shows.
            hu = np.where(hu > 0.5 * hs, hu + 0.5 * hs, 0.0)
            hl = np.where(hl > 0.5 * hs, hl + 0.5 * hs, 0.0)
            _paint_mouth(frame, x0, y0, y1, top3, bot3, u, hu, hl, ht, lit_u, lit_l,
                         self._cavity, self._teeth, self._tongue, vis, self._src, True,
                         sx, su, sl, 1.0 / self._scale[1], self._split, hs)
            return
        _paint_mouth(frame, x0, y0, y1, top3, bot3, u, hu, hl, ht, lit_u, lit_l,
                     self._cavity, self._teeth, self._tongue, vis, self._src, False,
                     zero, zero, zero, 1.0, 0.5, zero)

    def _eye(self, frame: np.ndarray, index: int, v: np.ndarray, vo: np.ndarray,
             box: tuple[int, int, int, int]) -> None:
        upper, lower = self._eyes[index]
        neutral_out = self._warper.neutral_target_px
        if not (np.abs(vo[upper] - neutral_out[upper]) > 1e-6).any():
            return
        info = self._eye_info[index]
        n = self._neutral
        # The eyeball moves with the eye corners only (a blink must not move it).
        sim = _similarity(n[upper[0]], n[upper[-1]], v[upper[0]], v[upper[-1]])
        lid0 = n[upper] @ sim[:, :2].T + sim[:, 2]  # neutral lid, carried with the eye
        lid0 = (lid0 + 0.5) * self._scale - 0.5
        up, lo = vo[upper], vo[lower]
        xmin = min(up[:, 0].min(), lo[:, 0].min())
        xmax = max(up[:, 0].max(), lo[:, 0].max())
        x0 = max(int(np.floor(xmin)) - 1, box[0])
        x1 = min(int(np.ceil(xmax)) + 2, box[2])
        if x1 <= x0:
            return
        xs = np.arange(x0, x1, dtype=np.float64)
        lx, ly = _run(lid0)
        ux, uy = _run(up)
        d = np.interp(xs, ux, uy) - np.interp(xs, lx, ly)
        if d.max() < 0.25:
            return  # no blink: the warp alone is right
        width = info["width"] * float(self._scale.mean())
        lash_w = max(0.6, 0.03 * width)
        reach = 3.0 * lash_w
        # How closed the eye is: the lid's travel over the neutral opening. The
        # lid edge is drawn between the drawn eye's top and bottom by that
        # amount, and snaps shut near full closure (the expression's lid often
        # stops a little short).
        opening0 = np.maximum(np.interp(ux, *_run(lo)) - np.interp(ux, lx, ly), 1e-3)
        travel = np.maximum(uy - np.interp(ux, lx, ly), 0.0)
        closure = float(np.clip(travel.sum() / opening0.sum(), 0.0, 1.0))
        snap = float(np.clip((closure - 0.5) / 0.35, 0.0, 1.0))
        closure = closure + (1.0 - closure) * snap * snap * (3.0 - 2.0 * snap)
        to_frame = lambda run: (run @ sim[:, :2].T + sim[:, 2] + 0.5) * self._scale - 0.5  # noqa: E731
        tx, ty = _run(to_frame(info["top"]))
        bx_, by_ = _run(to_frame(info["bot"]))
        x0 = max(int(np.floor(min(tx[0], bx_[0]))), box[0])
        x1 = min(int(np.ceil(max(tx[-1], bx_[-1]))) + 1, box[2])
        if x1 <= x0:
            return
        xs = np.arange(x0, x1, dtype=np.float64)
        sub = xs[:, None] + _SUBCOLS[None, :]
        lid3 = np.interp(sub, tx, ty)
        bot3 = np.maximum(np.interp(sub, bx_, by_), lid3)
        top3 = lid3 + closure * (bot3 - lid3)
        top = top3[:, 1].copy()
        d = top - lid3[:, 1]
        y0 = max(int(np.floor(lid3.min() - reach)) - 1, box[1])
        y1 = min(int(np.ceil(bot3.max() + reach + 0.1 * width)) + 2, box[3])
        if y1 <= y0:
            return
        # Frame pixel -> posed source pixel -> neutral source pixel (inverse similarity).
        inv = cv2.invertAffineTransform(sim)
        sx, sy = self._scale
        pre = np.array([[1.0 / sx, 0.0, 0.5 / sx - 0.5], [0.0, 1.0 / sy, 0.5 / sy - 0.5]])
        m = inv[:, :2] @ pre
        m = np.column_stack([m[:, :2], inv[:, :2] @ pre[:, 2] + inv[:, 2]])
        band = max(1.0, 0.07 * width)
        _paint_eye(frame, x0, y0, y1, lid3, top3, bot3, top, d, np.ascontiguousarray(m), band, lash_w,
                   info["lash"], 0.8, self._src)


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels now, not on the first frame."""
    img = np.full((48, 48, 3), 128, np.uint8)
    pts = np.array([[8, 20], [16, 16], [24, 15], [32, 16], [40, 20], [16, 24], [24, 25], [32, 24],
                    [0, 0], [47, 0], [0, 47], [47, 47]], np.float64)
    tris = np.array([[0, 1, 5], [1, 2, 6], [1, 6, 5], [2, 3, 6], [3, 7, 6], [3, 4, 7],
                     [8, 9, 2], [8, 0, 10], [9, 11, 4], [10, 11, 4]])
    r = FaceRenderer(img, pts, tris, inner_lip_upper=[0, 1, 2, 3, 4], inner_lip_lower=[0, 5, 6, 7, 4],
                     outer_lip_upper=[0, 1, 2, 3, 4], outer_lip_lower=[0, 5, 6, 7, 4],
                     eyes=[([0, 1, 2, 3, 4], [0, 5, 6, 7, 4])])
    moved = pts.copy()
    moved[1:4, 1] += 2.0
    r.render(moved)
