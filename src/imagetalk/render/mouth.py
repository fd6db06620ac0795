"""The mouth interior, painted where the inner lips part: cavity, teeth, tongue, or the source's own.

Where the inner lip contour is open, the region between the inner lips is
painted: a cavity of the lips' own colour darkened toward its back and under
the upper lip; the upper teeth as one soft band hanging from the upper lip,
lit from above, scaled to the mouth's width, the separations between teeth
barely visible; the lower teeth standing on the lower lip only when the mouth
opens wide; and a tongue that lies low in an open mouth and comes forward
behind the teeth for l, n, d and t. Every colour comes from this face's lips
and skin (a grey picture gets a grey mouth). If the source mouth is already
open (teeth in a smile), its interior is split at its darkest row: the upper
part is carried with the upper lip and the lower part with the lower lip,
unstretched; where the two meet they join without a seam, and where they part
the cavity shows between them.

Coordinates follow :mod:`imagetalk.render.warp`: pixel centres at integers;
output pixels relate to source pixels by ``(v + 0.5) * scale - 0.5``.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from imagetalk.render._numba import njit
from imagetalk.render.contours import _between, _lines, _poly_mask, _run, _sample
from imagetalk.render.mouth_inputs import CarriedInterior, MouthColours, MouthColumns, mouth_colours, shown_cavity

__all__ = ["MouthInterior"]

#: Tooth boundaries across the mouth (u in [-1, 1]), central incisors widest.
_UPPER_GAPS = np.array([0.0, 0.25, 0.46, 0.63, 0.77, 0.88])
_LOWER_GAPS = np.array([0.0, 0.14, 0.28, 0.42, 0.56, 0.7, 0.82])
#: Around the cut of a source's open interior, the band that stretches when the mouth opens wider than
#: the picture's, when no darker rows stand out (a mouth open on darkness): the middle 30 %.
_DEFAULT_BAND = (0.35, 0.65)
#: How dark a separation between two teeth is at its centre: barely visible, never an outline.
_SEPARATION_DEPTH = 0.06
#: The gap between the inner lips over the mouth's width at which the upper teeth are fully shown, and
#: the range over which the lower teeth come in: they show only on wide shapes (an open a, a round o).
_UPPER_TEETH_FULL = 0.06
#: The upper teeth's biting edge below where the lips meet at rest, as a share of the mouth's width.
_INCISAL_BELOW = 0.05
#: Over this share of the half width next to each corner the opening fades into the lips.
_CORNER_SOFTNESS = 0.15
_LOWER_TEETH_FROM, _LOWER_TEETH_FULL = 0.28, 0.42
#: How wide a separation between two teeth is (in u), upper and lower.
_UPPER_GAP_WIDTH, _LOWER_GAP_WIDTH = 0.035, 0.03

# The kernels' inputs are NamedTuples (numba passes them into nopython code); they live in mouth_inputs.


# --------------------------------------------------------------------------- numba kernels


@njit(cache=True, nogil=True, inline="always")
def _blend(r, g, bl, colour, lit, al):
    """``(r, g, bl)`` moved toward ``colour * lit`` by the fraction ``al``."""
    return r + (colour[0] * lit - r) * al, g + (colour[1] * lit - g) * al, bl + (colour[2] * lit - bl) * al


@njit(cache=True, nogil=True, inline="always")
def _interior(cols, colours, c, a, b, t, height, uu, teeth):
    """The synthetic interior at one pixel of column ``c``: cavity, then tongue, lower and upper teeth.

    ``a`` is the pixel's distance below the upper lip, ``b`` above the lower
    lip, ``t`` its place between them (0 to 1), ``height`` the opening and
    ``uu`` the square of the column's place across the mouth; ``teeth`` is 0 where the
    source's own teeth are shown instead of synthetic ones, else 1.
    """
    # Cavity: the back of the mouth (the middle of the opening, away from the corners) gets the least
    # light, and the upper lip shadows what is right under it.
    depth = (1.0 - (2.0 * t - 1.0) ** 2) * (1.0 - 0.7 * uu)
    under_lip = 1.0 - 0.35 * np.exp(-max(a, 0.0) / max(0.2 * height, 0.7))
    front, back = colours.cavity, colours.back
    r = (front[0] + (back[0] - front[0]) * depth) * under_lip
    g = (front[1] + (back[1] - front[1]) * depth) * under_lip
    bl = (front[2] + (back[2] - front[2]) * depth) * under_lip
    ht = cols.tongue[c]
    if ht > 0.0:
        al = min(max((ht - b + 0.5 * cols.soft) / (0.3 * ht + cols.soft), 0.0), 1.0)  # a rounded top, not a cut edge
        if al > 0.0:
            # The tongue's top catches the light, its root and its sides are in shadow; a tongue that
            # comes forward is nearer the light.
            top = min(max(b / ht, 0.0), 1.0)
            lit = (0.48 + 0.15 * cols.tongue_forward + 0.3 * top) * (1.0 - 0.45 * uu)
            r, g, bl = _blend(r, g, bl, colours.tongue, lit, al)
    hl = cols.lower_teeth[c]
    if hl > 0.0:
        al = min(max((hl - b) / cols.soft + 0.5, 0.0), 1.0) * cols.lower_shown * teeth
        if al > 0.0:
            # Lower teeth sit in the shadow of the upper ones; their edges catch a little light.
            lit = cols.lower_lit[c] * (0.62 + 0.18 * min(max(b / hl, 0.0), 1.0))
            r, g, bl = _blend(r, g, bl, colours.teeth, lit, al)
    hu = cols.upper_teeth[c]
    if hu > 0.0:
        al = min(max((hu - a) / cols.soft + 0.5, 0.0), 1.0) * cols.upper_shown * teeth
        if al > 0.0:
            # Lit from above: brightest under the lip, a little greyer toward the biting edge.
            down = min(max(a / hu, 0.0), 1.0)
            lit = cols.upper_lit[c] * (0.94 - 0.08 * down * down)
            r, g, bl = _blend(r, g, bl, colours.teeth, lit, al)
    return r, g, bl


@njit(cache=True, nogil=True, inline="always")
def _carried(carried, cols, colours, c, a, b, t, height, uu):
    """The source's own interior at one pixel of column ``c`` (``a``, ``b`` and ``height`` as in :func:`_interior`).

    The source interior's upper part rides on the upper lip and its lower part on the lower lip, each
    unstretched. Opening wider than the source, the band between them (around the cut) is stretched,
    and darkens as it deepens; closing further, the two parts slide behind the lips and meet at the cut,
    which lies on the darkest row (the gap between the teeth), so no seam shows where they meet. A
    source with no dark band to stretch (teeth together in a smile) opens on the synthetic cavity and
    tongue instead, with its own teeth on the lips.
    """
    hs = carried.height[c]
    split = carried.split
    upper_part = carried.band_top * hs
    lower_part = (1.0 - carried.band_bottom) * hs
    shade = 1.0
    if height >= upper_part + lower_part:
        if a <= upper_part:
            row = carried.upper[c] + max(a, 0.0) * carried.rows_per_px
        elif b <= lower_part:
            row = carried.lower[c] - max(b, 0.0) * carried.rows_per_px
        else:
            middle = height - upper_part - lower_part
            band = (carried.band_bottom - carried.band_top) * hs
            if band * carried.rows_per_px < 1.5:
                r, g, bl = _interior(cols, colours, c, a - upper_part, b - lower_part,
                                     (a - upper_part) / max(middle, 1e-6), middle, uu, 0.0)
                # Teeth that just part show their edges' colour first, not a dark hairline: the cavity
                # comes in over the first three pixels of the gap.
                k = min(middle / 3.0, 1.0)
                if k < 1.0:
                    er, eg, eb = _sample(carried.src, carried.column[c], carried.upper[c] + split * hs
                                         * carried.rows_per_px)
                    r = er + (r - er) * k
                    g = eg + (g - eg) * k
                    bl = eb + (bl - eb) * k
                # The teeth's edges are antialiased against the cavity: a pixel they half cover is half theirs.
                up = min(max((upper_part - a) / cols.soft + 0.5, 0.0), 1.0)
                down = min(max((lower_part - b) / cols.soft + 0.5, 0.0), 1.0)
                if up > 0.0:
                    er, eg, eb = _sample(carried.src, carried.column[c], carried.upper[c] + upper_part
                                         * carried.rows_per_px)
                    r, g, bl = r + (er - r) * up, g + (eg - g) * up, bl + (eb - bl) * up
                if down > 0.0:
                    er, eg, eb = _sample(carried.src, carried.column[c], carried.lower[c] - lower_part
                                         * carried.rows_per_px)
                    r, g, bl = r + (er - r) * down, g + (eg - g) * down, bl + (eb - bl) * down
                return r, g, bl
            f = (a - upper_part) / max(middle, 1e-6)
            row = carried.upper[c] + (upper_part + f * band) * carried.rows_per_px
            stretch = middle / max(band, 0.5)
            if stretch > 1.0:
                shade = 1.0 / np.sqrt(1.0 + 0.3 * (stretch - 1.0) * (1.0 - (2.0 * f - 1.0) ** 2))
                # A few dark rows stretched far draw each column's tooth tips as long vertical bars;
                # the cavity fades in over them, keeping the picture's own rows where the band joins
                # the teeth.
                w = min((stretch - 1.0) / 2.0, 1.0) * min(8.0 * f * (1.0 - f), 1.0)
                if w > 0.0:
                    r, g, bl = _interior(cols, colours, c, a - upper_part, b - lower_part, f, middle, uu, 0.0)
                    pr, pg, pb = _sample(carried.src, carried.column[c], row)
                    k = shade * (1.0 - w)
                    return pr * k + r * w, pg * k + g * w, pb * k + bl * w
    elif a <= split * height:
        row = carried.upper[c] + max(a, 0.0) * carried.rows_per_px
    else:
        row = carried.lower[c] - max(b, 0.0) * carried.rows_per_px
    pr, pg, pb = _sample(carried.src, carried.column[c], row)
    return pr * shade, pg * shade, pb * shade


@njit(cache=True, nogil=True, inline="always")
def _soft_overlap(y, top, bot, soft):
    """How much of a pixel at row ``y``, blurred over ``soft`` rows, lies in ``[top, bot]`` (0 to 1)."""
    lo = max(y - 0.5 * soft, top)
    hi = min(y + 0.5 * soft, bot)
    return (hi - lo) / soft if hi > lo else 0.0


@njit(cache=True, nogil=True)
def _paint_mouth(out, x0, y0, y1, cols, colours, carried):
    """Paint the open mouth into ``out`` over columns ``x0 .. x0 + len(cols.u)`` and rows ``y0 .. y1``, in place.

    Parameters
    ----------
    out : (h, w, 3) uint8 array
        The frame, written.
    x0, y0, y1 : int
        First column, and the rows (half-open) that may be painted.
    cols : MouthColumns
    colours : MouthColours
    carried : CarriedInterior
    """
    h = out.shape[0]
    soft = cols.soft
    top3 = cols.top3
    bot3 = cols.bot3
    for c in range(cols.u.shape[0]):
        t0 = top3[c, 0]
        t1 = top3[c, 1]
        t2 = top3[c, 2]
        b0 = bot3[c, 0]
        b1 = bot3[c, 1]
        b2 = bot3[c, 2]
        if b0 <= t0 and b1 <= t1 and b2 <= t2:
            continue
        ylo = max(int(np.floor(min(t0, min(t1, t2)) - 0.5 * soft)), y0, 0)
        yhi = min(int(np.ceil(max(b0, max(b1, b2)) + 0.5 * soft)), y1 - 1, h - 1)
        x = x0 + c
        top = t1
        height = b1 - t1
        uu = cols.u[c] * cols.u[c]
        # The opening fades out into the lips at its corners, so the corners are soft, not inked points.
        corner = min(max((1.0 - abs(cols.u[c])) / _CORNER_SOFTNESS, 0.0), 1.0)
        corner = corner * corner * (3.0 - 2.0 * corner)
        for y in range(ylo, yhi + 1):
            cov = (_soft_overlap(y, t0, b0, soft) + _soft_overlap(y, t1, b1, soft)
                   + _soft_overlap(y, t2, b2, soft)) * (corner / 3.0)
            if cov <= 0.0:
                continue
            a = y - top  # below the upper lip
            b = b1 - y  # above the lower lip
            t = min(max(a / height, 0.0), 1.0) if height > 1e-3 else 0.5
            if carried.on:
                r, g, bl = _carried(carried, cols, colours, c, a, b, t, height, uu)
            else:
                r, g, bl = _interior(cols, colours, c, a, b, t, height, uu, 1.0)
            px = out[y, x]
            px[0] = np.uint8(min(max(px[0] + (r - px[0]) * cov + 0.5, 0.0), 255.0))
            px[1] = np.uint8(min(max(px[1] + (g - px[1]) * cov + 0.5, 0.0), 255.0))
            px[2] = np.uint8(min(max(px[2] + (bl - px[2]) * cov + 0.5, 0.0), 255.0))


# --------------------------------------------------------------------------- helpers


def _gaps(u: np.ndarray, bounds: np.ndarray, width: float) -> np.ndarray:
    """Brightness across the teeth: faint, soft separations between teeth, shadow toward the corners."""
    d = np.abs(np.abs(u)[:, None] - bounds[None, :]).min(axis=1)
    separation = 1.0 - _SEPARATION_DEPTH * np.exp(-((d / max(width, 1e-3)) ** 2))
    return separation * (1.0 - 0.25 * u**2)


def _mean_gap(vertices: np.ndarray, upper: np.ndarray, lower: np.ndarray) -> float:
    """Mean distance between the middle three upper/lower inner lip vertex pairs, in px."""
    mid = len(upper) // 2
    sel = slice(max(mid - 1, 1), min(mid + 2, len(upper) - 1))
    gaps = vertices[lower[sel], 1] - vertices[upper[sel], 1]
    return float(gaps.sum() / len(gaps))  # np.mean's own arithmetic, without its Python wrapper (a frame's cost)


# --------------------------------------------------------------------------- the mouth of one face


class MouthInterior:
    """The mouth of one face: its colours and its own interior found once, the open mouth painted per frame.

    Parameters
    ----------
    src : (H, W, 3) uint8 array
        The neutral face, C-contiguous.
    neutral : (V, 2) float array
        Neutral vertex positions in source pixels.
    inner_upper, inner_lower, outer_upper, outer_lower : sequence of int
        Inner and outer lip contour vertices, corner to corner (corners shared).
    scale : (2,) float array
        Output pixels per source pixel, per axis.
    neutral_out : (V, 2) float array
        The neutral vertex positions in output pixels.

    Attributes
    ----------
    carry : bool
        Whether the source mouth is open, so its own interior rides on the lips.
    """

    def __init__(self, src: np.ndarray, neutral: np.ndarray, inner_upper: Sequence[int], inner_lower: Sequence[int],
                 outer_upper: Sequence[int], outer_lower: Sequence[int], scale: np.ndarray,
                 neutral_out: np.ndarray, skull: Sequence[int] = ()) -> None:
        self._src = src
        self._neutral = neutral
        self._scale = scale
        self._neutral_out = neutral_out
        self._iu = np.asarray(inner_upper, np.int64)
        self._il = np.asarray(inner_lower, np.int64)
        self._ou = np.asarray(outer_upper, np.int64)
        self._ol = np.asarray(outer_lower, np.int64)
        self._mouth_ids = np.unique(np.concatenate([self._iu, self._il]))
        self._skull = np.asarray(skull, np.int64)
        # Where the lips meet at rest (output px): the upper teeth's biting edge lies just below it, and
        # rides with the head, not with the lips.
        self._stomion = _run(0.5 * (neutral_out[self._iu] + neutral_out[self._il]))
        self._teeth_width = max(float(self._stomion[0][-1] - self._stomion[0][0]), 1.0)
        # Edges inside the mouth spread over the picture's enlargement (at least a pixel).
        self._soft = max(1.0, float(scale[1]))
        # The neutral inner lips as runs, for carrying the picture's own interior.
        self._neutral_runs = (_run(neutral[self._iu]), _run(neutral[self._il]))
        v = neutral
        outer = np.concatenate([v[self._ou], v[self._ol][-2:0:-1]])
        inner = np.concatenate([v[self._iu], v[self._il][-2:0:-1]])
        self._mouth_height = max(float(np.ptp(outer[:, 1])), 1.0)
        self._neutral_gap = max(_mean_gap(v, self._iu, self._il), 0.0)
        self._colours = self._find_colours(outer, inner)
        self.carry, self._split, self._band = self._find_split(inner)
        if self.carry and self._band[1] > self._band[0]:
            self._colours = shown_cavity(self._colours, src, self._neutral_runs, self._band)
        zero = np.zeros(1)
        self._nothing_carried = CarriedInterior(False, src, zero, zero, zero, 1.0, 0.5, 0.35, 0.65, zero)

    def web_parameters(self, origin: Sequence[float] = (0.0, 0.0)) -> dict:
        """What a browser needs to paint this interior as :meth:`paint` does (plain floats and lists).

        ``origin`` is added to the neutral inner lip runs, to give them in whole-image pixels. See
        :func:`imagetalk.render.mouth_web.web_parameters`.
        """
        from imagetalk.render.mouth_web import web_parameters

        return web_parameters(self, origin)

    # ----------------------------------------------------------------- set-up (once per face)

    def _find_colours(self, outer: np.ndarray, inner: np.ndarray) -> MouthColours:
        """Colours from the face: lips (outer minus inner polygon) and the skin around them."""
        src = self._src
        margin = int(max(2, 0.3 * np.ptp(outer[:, 0])))
        x0 = max(int(outer[:, 0].min()) - margin, 0)
        y0 = max(int(outer[:, 1].min()) - margin, 0)
        x1 = min(int(outer[:, 0].max()) + margin + 1, src.shape[1])
        y1 = min(int(outer[:, 1].max()) + margin + 1, src.shape[0])
        lip = np.array([150.0, 80.0, 80.0])
        skin = np.array([190.0, 150.0, 130.0])
        highlight = 200.0
        if x1 > x0 + 2 and y1 > y0 + 2:
            region = src[y0:y1, x0:x1].astype(np.float64)
            m_out = _poly_mask(region.shape[:2], outer - (x0, y0))
            m_in = _poly_mask(region.shape[:2], inner - (x0, y0))
            lips = m_out & ~m_in
            if lips.sum() > 4:
                lip = np.median(region[lips], axis=0)
            ring = ~cv2.dilate(m_out.view(np.uint8), np.ones((5, 5), np.uint8)).view(bool)
            if ring.any():
                skin = np.median(region[ring], axis=0)
                highlight = float(np.percentile(region[ring].mean(axis=1), 95))
        return mouth_colours(lip, skin, highlight)

    def _find_split(self, inner: np.ndarray) -> tuple[bool, float, tuple[float, float]]:
        """Whether the source mouth is open, where to split its interior, and its band that stretches.

        The upper part rides on the upper lip, the lower part on the lower
        lip. The darkest row between the teeth, when there is one, hides the
        seam; otherwise the interior is split in the middle. The band is the
        run of dark rows around the cut (the gap between the teeth), so that
        opening wider stretches darkness, never the teeth.
        """
        src, v = self._src, self._neutral
        src_area = 0.5 * abs(float(np.dot(inner[:, 0], np.roll(inner[:, 1], -1))
                                   - np.dot(inner[:, 1], np.roll(inner[:, 0], -1))))
        if not (self._neutral_gap > 1.0 and src_area > 4.0):
            return False, 0.5, _DEFAULT_BAND
        ux, uy = _run(v[self._iu])
        lx, ly = _run(v[self._il])
        left, right = max(ux[0], lx[0]), min(ux[-1], lx[-1])
        mid, half = 0.5 * (left + right), 0.5 * (right - left)
        cols = np.arange(np.ceil(mid - 0.6 * half), np.floor(mid + 0.6 * half) + 1)
        if not cols.size:
            return True, 0.5, _DEFAULT_BAND
        ts = np.linspace(0.1, 0.9, 17)
        lum = _between(src, (ux, uy), (lx, ly), cols, ts).astype(np.float64).mean(axis=2).mean(axis=1)
        # A dark row in the middle third, brighter (teeth) on both sides.
        mid_rows = (ts >= 0.3) & (ts <= 0.7)
        k = int(np.flatnonzero(mid_rows)[np.argmin(lum[mid_rows])])
        if lum[k] >= 0.85 * min(lum[:k].max(), lum[k + 1:].max()) and lum.min() > 0.6 * lum.max():
            # All bright, no gap between the teeth: nothing to stretch, the cavity opens at the middle.
            return True, 0.5, (0.5, 0.5)
        if lum[k] < 0.85 * min(lum[:k].max(), lum[k + 1:].max()):
            dark = lum[k] + 0.35 * (min(lum[:k].max(), lum[k + 1:].max()) - lum[k])
            top, bottom = k, k
            while top > 0 and lum[top - 1] <= dark:
                top -= 1
            while bottom < len(ts) - 1 and lum[bottom + 1] <= dark:
                bottom += 1
            step = float(ts[1] - ts[0])
            return True, float(ts[k]), (float(ts[top]) - 0.5 * step, float(ts[bottom]) + 0.5 * step)
        return True, 0.5, _DEFAULT_BAND

    # ----------------------------------------------------------------- per frame

    def paint(self, frame: np.ndarray, v: np.ndarray, vo: np.ndarray, box: tuple[int, int, int, int],
              tongue_forward: float = 0.0) -> float:
        """Paint the open mouth into ``frame``, in place, inside ``box``.

        Parameters
        ----------
        frame : (h, w, 3) uint8 array
            The warped frame.
        v, vo : (V, 2) float arrays
            Posed vertex positions in source and in output pixels.
        box : (x0, y0, x1, y1)
            The half-open box the warp changed (output pixels).
        tongue_forward : float
            0: the tongue lies low; 1: its tip is up behind the upper teeth (l, n, d, t).

        Returns
        -------
        float
            The mouth's opening relative to the neutral, as a fraction of the
            neutral outer lip height; 0 when the lips did not move.
        """
        ids = self._mouth_ids
        if not (np.abs(vo[ids] - self._neutral_out[ids]) > 1e-6).any():
            return 0.0
        up, lo = vo[self._iu], vo[self._il]
        gap = _mean_gap(v, self._iu, self._il)
        opening = max(gap - self._neutral_gap, 0.0) / self._mouth_height
        if not self.carry and gap * self._scale[1] < 0.3:
            return opening
        xmin = min(up[:, 0].min(), lo[:, 0].min())
        xmax = max(up[:, 0].max(), lo[:, 0].max())
        x0 = max(int(np.floor(xmin)) - 1, box[0])
        x1 = min(int(np.ceil(xmax)) + 2, box[2])
        spread = int(np.ceil(self._soft))  # a soft edge reaches this far past the lips
        y0 = max(int(np.floor(min(up[:, 1].min(), lo[:, 1].min()))) - spread, box[1])
        y1 = min(int(np.ceil(max(up[:, 1].max(), lo[:, 1].max()))) + 1 + spread, box[3])
        if x1 <= x0 or y1 <= y0:
            return opening
        xs = np.arange(x0, x1, dtype=np.float64)
        # The mean, as np.mean computes it (sum, then divide), without its Python wrapper.
        shift = (vo[self._skull] - self._neutral_out[self._skull]).sum(axis=0) / self._skull.size if self._skull.size \
            else np.zeros(2)
        incisal = np.interp(xs - shift[0], *self._stomion) + shift[1]
        cols = self._columns(xs, up, lo, tongue_forward, incisal)
        carried = self._nothing_carried
        if self.carry:
            # The source's own interior, split: its upper part rides on the upper
            # lip, its lower part on the lower lip, over the synthetic interior.
            carried = self._carried(xs, up, lo)
        _paint_mouth(frame, x0, y0, y1, cols, self._colours, carried)
        return opening

    def _columns(self, xs: np.ndarray, up: np.ndarray, lo: np.ndarray, tongue_forward: float,
                 incisal: np.ndarray) -> MouthColumns:
        """The synthetic interior at output columns ``xs`` for inner lips ``up``, ``lo`` (output pixels).

        ``incisal`` is where the lips met at rest, at each column, moved with the head: the upper teeth
        hang from the skull, so they show from the upper lip down to a little below it.
        """
        top3, bot3 = _lines(xs, up, lo)
        ux, _ = _run(up)
        left, right = ux[0], ux[-1]
        half = max(0.5 * (right - left), 1e-3)
        # np.minimum(np.maximum()) is np.clip's arithmetic without its Python wrapper, which cost more than the
        # clipping on these few columns (seven times a frame).
        u = np.minimum(np.maximum((xs - 0.5 * (left + right)) / half, -1.0), 1.0)
        arch = np.sqrt(1.0 - u**2)
        height = np.maximum(bot3[:, 1] - top3[:, 1], 0.0)
        width = 2.0 * half
        # How far the lips part, over the mouth's width, in the middle: what decides how much shows.
        gap = float(height.max(initial=0.0)) / width
        # Toward the corners the teeth turn away into the cheeks' shadow: they fade out before the corners.
        fade = np.minimum(np.maximum((0.95 - np.abs(u)) / 0.35, 0.0), 1.0)
        # The upper teeth: from the upper lip down to their biting edge, fixed to the head a little below
        # where the lips met at rest; a raised upper lip shows more of them, a dropped jaw none the more.
        edge = incisal + _INCISAL_BELOW * self._teeth_width * np.sqrt(arch)
        hu = np.minimum(np.maximum(edge - top3[:, 1], 0.0), 0.6 * height) * (fade > 0)
        # The lower teeth: only the middle ones, mostly behind the lower lip, fading into shadow.
        fade_lower = np.minimum(np.maximum((0.6 - np.abs(u)) / 0.25, 0.0), 1.0)
        hl = np.minimum(width * 0.045 * arch, 0.2 * height) * (fade_lower > 0)
        # The tongue lies low in an open mouth (a hump behind the lower teeth) and fills the mouth up to
        # the upper teeth when its tip comes forward; it narrows toward the corners.
        forward = float(min(max(tongue_forward, 0.0), 1.0))
        ht = height * (0.38 + 0.36 * forward) * arch ** (0.5 + forward)
        return MouthColumns(top3=top3, bot3=bot3, u=u, upper_teeth=hu, lower_teeth=hl, tongue=ht,
                            upper_lit=_gaps(u, _UPPER_GAPS, _UPPER_GAP_WIDTH) * fade**0.5,
                            lower_lit=_gaps(u, _LOWER_GAPS, _LOWER_GAP_WIDTH) * fade_lower**0.5,
                            upper_shown=float(min(max(gap / _UPPER_TEETH_FULL, 0.0), 1.0)),
                            lower_shown=float(min(max((gap - _LOWER_TEETH_FROM)
                                                      / (_LOWER_TEETH_FULL - _LOWER_TEETH_FROM), 0.0), 1.0)),
                            tongue_forward=forward, soft=self._soft)

    def _carried(self, xs: np.ndarray, up: np.ndarray, lo: np.ndarray) -> CarriedInterior:
        """Where each output column samples the source's own interior, for inner lips ``up``, ``lo``."""
        (sux, suy), (slx, sly) = self._neutral_runs
        fux, _ = _run(up)
        flx, _ = _run(lo)
        sx = 0.5 * (np.interp(xs, fux, sux) + np.interp(xs, flx, slx))
        su = np.interp(sx, sux, suy)
        sl = np.interp(sx, slx, sly)
        hs = np.maximum(sl - su, 0.0) * self._scale[1]
        return CarriedInterior(True, self._src, sx, su, sl, 1.0 / self._scale[1], self._split, *self._band, hs)
