"""Eyelids: a blink covers the eye with the lid instead of squashing it (paper §5.4 and its future work).

A blink moves the upper lid vertices down. The warp stretches the lid skin
above them down with it, and this module covers, instead of squashing, the
eye: inside the current opening the eyeball is shown at its neutral place
(moved only with the eye corners), so the lid slides over the iris. The lid's
own margin (lashes, lid edge) is carried down with the lid, and a soft lash
line is drawn at the moving edge. At full blink the eye region is lid skin
only.

Coordinates follow :mod:`imagetalk.render.warp`: pixel centres at integers;
output pixels relate to source pixels by ``(v + 0.5) * scale - 0.5``.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from numba import njit

from imagetalk.render.contours import _SUBCOLS, _overlap, _run, _sample, _similarity

__all__ = ["Eyelid"]


# --------------------------------------------------------------------------- numba kernel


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


# --------------------------------------------------------------------------- the lids of one eye


class Eyelid:
    """One eye of one face: its drawn extent and lash colour found once, the closing lid painted per frame.

    Parameters
    ----------
    src : (H, W, 3) uint8 array
        The neutral face, C-contiguous.
    neutral : (V, 2) float array
        Neutral vertex positions in source pixels.
    upper, lower : sequence of int
        Upper and lower lid contour vertices, corner to corner (corners shared).
    scale : (2,) float array
        Output pixels per source pixel, per axis.
    neutral_out : (V, 2) float array
        The neutral vertex positions in output pixels.
    """

    def __init__(self, src: np.ndarray, neutral: np.ndarray, upper: Sequence[int], lower: Sequence[int],
                 scale: np.ndarray, neutral_out: np.ndarray) -> None:
        self._src = src
        self._neutral = neutral
        self._scale = scale
        self._neutral_out = neutral_out
        self._upper = upper = np.asarray(upper, np.int64)
        self._lower = lower = np.asarray(lower, np.int64)
        v = neutral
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
        self._lash = np.minimum(lash, 0.55 * skin)
        self._width = width
        self._top, self._bot = self._eye_extent(pts, v[lower], width)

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

    # ----------------------------------------------------------------- per frame

    def paint(self, frame: np.ndarray, v: np.ndarray, vo: np.ndarray, box: tuple[int, int, int, int]) -> None:
        """Paint the lid over the eye into ``frame``, in place, inside ``box``, when the lid has come down.

        Parameters
        ----------
        frame : (h, w, 3) uint8 array
            The warped frame.
        v, vo : (V, 2) float arrays
            Posed vertex positions in source and in output pixels.
        box : (x0, y0, x1, y1)
            The half-open box the warp changed (output pixels).
        """
        upper, lower = self._upper, self._lower
        neutral_out = self._neutral_out
        if not (np.abs(vo[upper] - neutral_out[upper]) > 1e-6).any():
            return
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
        width = self._width * float(self._scale.mean())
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
        tx, ty = _run(to_frame(self._top))
        bx_, by_ = _run(to_frame(self._bot))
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
                   self._lash, 0.8, self._src)
