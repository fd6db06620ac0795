"""Eyes: an eyeball whose iris moves with the gaze, and lids that close over it (paper §5.4 and its future work).

Set-up, once per eye, from the picture alone:

- the **drawn eye** per column, grown from the mask's lids through pixels unlike the skin (fitted lids often
  sit inside a drawn eye);
- the **bare eyeball**: the picture's eye with its iris cut out and the white filled in, row by row, from
  the white on either side;
- the **iris**: a disc cut from the picture, its part hidden under the lids completed from the part
  that shows (mirrored about its centre row, else the mean of its ring);
- the **lid anchor**: a line above the lid, halfway to the brow, that does not move.

Per frame, in the eye's box only: between the anchor and the lid's edge the lid skin stretches down (its
margin, lashes and lid line, carried unstretched with the edge); between the edge and the lower lid the
bare eyeball with the iris at ``1.03 x iris diameter x sin(angle)`` from its place, clipped by the lids,
so no white shows outside the lids and no iris on skin. At the lowest point of a blink the edge meets
the lower lid along the whole eye. Outside the eye's box nothing is touched.

Coordinates follow :mod:`imagetalk.render.warp`: pixel centres at integers; output pixels relate to source
pixels by ``(v + 0.5) * scale - 0.5``.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from imagetalk.render.contours import _run
from imagetalk.render.eye_kernels import _paint_frame
from imagetalk.render.eye_setup import _complete_disc, _eye_extent, _fill_rows, _lash_colour, _lash_height
from imagetalk.types import GAZE_MAX_DEG, IRIS_TRAVEL

__all__ = ["Eye", "iris_offset_px"]

#: Shut, the upper lid reaches this share of the lower lid's depth below it, over the lower lashes.
_LOWER_COVER = 0.2
#: A lid closed less than this share of the eye is left to the warp (it follows the gaze); a blink's
#: lid is painted.
_PAINTED_LID = 0.2


#: How far from the iris's centre (in radii) the dark pixels joined to it are cut out with it.
_RIM_REACH = 1.5


def _dark_rim(crop: np.ndarray, hole: np.ndarray, opening: np.ndarray, near: np.ndarray) -> np.ndarray:
    """The dark pixels joined to the iris's hole beyond it: the rest of a drawn iris wider than its found
    circle (an ellipse, or a radius the model underestimated), which would stay behind as a crescent when the
    iris moves.

    Dark is nearer the iris's own grey than the white's. Only pixels inside the opening by a pixel count, so
    the lid lines at its edge stay.
    """
    lum = crop.astype(np.float64).mean(axis=2)
    white = opening & ~hole
    if not white.any():
        return np.zeros_like(hole)
    dark = lum <= 0.5 * (np.median(lum[hole]) + np.median(lum[white]))
    inner = cv2.erode(opening.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    candidates = ((dark & inner & near) | hole).astype(np.uint8)
    count, labels = cv2.connectedComponents(candidates, connectivity=8)
    joined = np.unique(labels[hole])
    return np.isin(labels, joined[joined > 0]) & ~hole


def iris_offset_px(radius_px: float, x_deg: float, y_deg: float) -> tuple[float, float]:
    """How far the iris moves for a gaze, in pixels of the picture, along the eye's axes (x right, y down).

    >>> [round(v, 2) for v in iris_offset_px(10.0, 30.0, -6.0)]
    [7.05, 2.15]
    """
    max_x, max_y = GAZE_MAX_DEG
    # Plain min and max: np.clip costs several times as much on one number, and this runs twice a frame.
    x = np.radians(min(max(x_deg, -max_x), max_x))
    y = np.radians(min(max(y_deg, -max_y), max_y))
    return float(IRIS_TRAVEL * 2.0 * radius_px * np.sin(x)), float(-IRIS_TRAVEL * 2.0 * radius_px * np.sin(y))


# --------------------------------------------------------------------------- one eye


class Eye:
    """One eye of one face: found once in the picture, painted per frame when its lid or its iris moves.

    Parameters
    ----------
    src : (H, W, 3) uint8 array
        The neutral face, C-contiguous.
    neutral : (V, 2) float array
        Neutral vertex positions in source pixels.
    upper, lower : sequence of int
        Upper and lower lid contour vertices, corner to corner (corners shared).
    brow_lower : sequence of int
        The brow's lower edge vertices above this eye; the lid's skin stretches only below halfway to it.
    scale : (2,) float array
        Output pixels per source pixel, per axis.
    neutral_out : (V, 2) float array
        The neutral vertex positions in output pixels.
    iris : ((float, float), float) or None
        The iris's centre and radius in source pixels; None: the eye has no iris to move.
    """

    def __init__(self, src: np.ndarray, neutral: np.ndarray, upper: Sequence[int], lower: Sequence[int],
                 brow_lower: Sequence[int], scale: np.ndarray, neutral_out: np.ndarray,
                 iris: tuple[tuple[float, float], float] | None = None) -> None:
        self._scale = scale
        self._mean_scale = float(np.mean(scale))
        self._upper = upper = np.asarray(upper, np.int64)
        self._lower = lower = np.asarray(lower, np.int64)
        pts = neutral[upper]
        self._width = width = float(np.hypot(*(pts[-1] - pts[0])))
        self._lash = _lash_colour(src, pts, width)
        self._top, self._bot, self._tone, self._skin_thr = _eye_extent(src, pts, neutral[lower], width)
        brow = neutral[np.asarray(brow_lower, np.int64)] if len(brow_lower) else pts - [0.0, 0.6 * width]
        bx, by = _run(brow)
        gap = np.clip(0.9 * (self._top[:, 1] - np.interp(self._top[:, 0], bx, by)), 1.0, 0.3 * width)
        # The lid's margin, carried unstretched with its edge: the lid line and the lashes above it (a
        # drawing's may stand a fifth of the eye tall), at least 7 % of the eye's width.
        self._margin = max(0.07 * width, _lash_height(src, self._top, width, self._tone, self._skin_thr))
        anchor = np.minimum(self._top[:, 1] - gap, self._top[:, 1] - self._margin - 1.0)
        # Nor past anything drawn between the lashes and the brow (a drawing's brow sits lower than the
        # mask's, a crease line): the first pixel up that is unlike the skin stops it.
        skin_thr = self._skin_thr
        for i, (x, top) in enumerate(self._top):
            column = src[:, int(x)].astype(np.float32)
            for y in range(int(np.floor(top - self._margin)) - 2, int(np.floor(anchor[i])) - 1, -1):
                if 0 <= y < src.shape[0] and np.abs(column[y] - self._tone).sum() > skin_thr:
                    anchor[i] = min(y + 1.5, top - self._margin - 1.0)
                    break
        self._anchor = np.column_stack([self._top[:, 0], anchor])
        # Where the lids meet when shut: an arc from corner to corner, as deep as the lower lid's middle.
        cx0, cx1 = pts[0, 0], pts[-1, 0]
        # The mask's lower lid sets the depth (the drawn eye's grown bottom takes in lashes and shadow);
        # below the arc the lower lid rises to meet it.
        lx, ly = _run(neutral[lower])
        mid_x = np.linspace(0.5 * (cx0 + cx1) - abs(cx1 - cx0) / 6, 0.5 * (cx0 + cx1) + abs(cx1 - cx0) / 6, 9)
        corner_line = np.interp(mid_x, [min(cx0, cx1), max(cx0, cx1)],
                                [pts[0, 1], pts[-1, 1]] if cx0 <= cx1 else [pts[-1, 1], pts[0, 1]])
        self._sag = max(float(np.mean(np.interp(mid_x, lx, ly) - corner_line)), 0.0)
        # The picture around the eye, with a margin for the bilinear samples.
        hh, ww = src.shape[:2]
        x0 = int(max(np.floor(self._top[:, 0].min()) - 3, 0))
        x1 = int(min(np.ceil(self._top[:, 0].max()) + 4, ww))
        y0 = int(max(np.floor(self._anchor[:, 1].min()) - 3, 0))
        # Below the eye as far as it is tall, for the skin a closing lid takes from there.
        y1 = int(min(np.ceil(self._bot[:, 1].max() + 0.08 * width
                             + np.ptp(np.concatenate([self._anchor[:, 1], self._bot[:, 1]]))) + 4, hh))
        self._origin = (float(x0), float(y0))
        self._crop = np.ascontiguousarray(src[y0:y1, x0:x1])
        # Stretched far, the lid's skin takes this copy: averaged along the lid over a third of the eye (lashes
        # drawn or real would stretch into vertical stripes), a little across it.
        along, across = max(3, int(0.35 * width) | 1), max(3, int(0.06 * width) | 1)
        self._lid_blur = np.ascontiguousarray(cv2.blur(cv2.GaussianBlur(self._crop, (across, across), 0),
                                                       (along, 1)))
        self._bare, self._iris, self._alpha, self._iris_corner, self.radius_px = self._cut_iris(iris)
        self._iris_centre = (float(iris[0][0]), float(iris[0][1])) if self.radius_px > 0.0 else (0.0, 0.0)
        self._rest_up = np.ascontiguousarray(pts, np.float64)
        self._rest_up_out = np.ascontiguousarray(neutral_out[upper], np.float64)
        corner = pts[-1] - pts[0]
        # Along the eye towards the image's right, whichever corner the contour starts from.
        self._axis = (corner if corner[0] >= 0 else -corner) / (np.hypot(*corner) or 1.0)

    def web_parameters(self, origin: Sequence[float] = (0.0, 0.0)) -> dict:
        """This eye's numbers and images for the web page's shader (``origin`` added to its pixels); see
        :func:`imagetalk.render.eyes_web.web_parameters`."""
        from imagetalk.render.eyes_web import web_parameters

        return web_parameters(self, origin)

    # ----------------------------------------------------------------- set-up

    def _opening_mask(self) -> np.ndarray:
        """Which crop pixels lie in the drawn eye (between its top and bottom lines)."""
        h, w = self._crop.shape[:2]
        ox, oy = self._origin
        xs = np.arange(w) + ox
        top = np.interp(xs, self._top[:, 0], self._top[:, 1], left=np.inf, right=np.inf)
        bot = np.interp(xs, self._bot[:, 0], self._bot[:, 1], left=-np.inf, right=-np.inf)
        ys = np.arange(h)[:, None] + oy
        return (ys >= top[None, :]) & (ys <= bot[None, :])

    def _cut_iris(self, iris):
        """The bare eyeball, the completed iris disc with its coverage, the disc's corner, and its radius."""
        none = (self._crop, np.zeros((1, 1, 3), np.uint8), np.zeros((1, 1)), (0.0, 0.0), 0.0)
        if iris is None:
            return none
        (cx, cy), radius = iris
        if not radius > 0.5:
            return none
        ox, oy = self._origin
        opening = self._opening_mask()
        h, w = opening.shape
        yy, xx = np.mgrid[0:h, 0:w]
        dist = np.hypot(xx + ox - cx, yy + oy - cy)
        # The limbus's dark rim and a drawing's outline round the iris go with it.
        hole = (dist <= 1.08 * radius + 1.5) & opening
        if not hole.any():
            return none
        hole |= _dark_rim(self._crop, hole, opening, dist <= _RIM_REACH * radius)
        bare = _fill_rows(self._crop, hole, opening)
        # The disc, its hidden part completed from what shows.
        size = int(np.ceil(radius)) + 2
        ix0, iy0 = int(np.floor(cx)) - size, int(np.floor(cy)) - size
        n = 2 * size + 2
        gy, gx = np.mgrid[0:n, 0:n]
        px, py = gx + ix0, gy + iy0
        cxl, cyl = px - int(ox), py - int(oy)
        inside = (cxl >= 0) & (cxl < w) & (cyl >= 0) & (cyl < h)
        shown = np.zeros((n, n), bool)
        shown[inside] = opening[cyl[inside], cxl[inside]]
        disc = np.clip(radius + 0.5 - np.hypot(px - cx, py - cy), 0.0, 1.0)
        colours = np.zeros((n, n, 3), np.float64)
        colours[inside] = self._crop[cyl[inside], cxl[inside]]
        shown &= disc > 0.0
        # A lid's wet line or the white reaching into the disc's rim is not iris: only the rim's pixels
        # no brighter than the iris's middle (and halfway to the white) count as shown.
        rim = np.hypot(px - cx, py - cy) > 0.6 * radius
        lum = colours.mean(axis=2)
        middle = lum[shown & ~rim]
        white = np.median(self._crop[opening & ~hole].mean(axis=1)) if (opening & ~hole).any() else 255.0
        if middle.size:
            shown &= ~rim | (lum <= 0.5 * (np.median(middle) + white))
        colours = _complete_disc(colours, shown, disc > 0.0, px - cx, py - cy)
        return (np.ascontiguousarray(bare), np.ascontiguousarray(np.clip(colours, 0, 255).astype(np.uint8)),
                np.ascontiguousarray(disc), (float(ix0), float(iy0)), float(radius))

    # ----------------------------------------------------------------- per frame

    def paint(self, frame: np.ndarray, v: np.ndarray, vo: np.ndarray, gaze_deg: tuple[float, float] = (0.0, 0.0),
              ) -> tuple[int, int, int, int] | None:
        """Paint the lid and the eyeball into ``frame`` in place, when either moved; the box painted.

        Parameters
        ----------
        frame : (h, w, 3) uint8 array
            The warped frame.
        v, vo : (V, 2) float arrays
            Posed vertex positions in source and in output pixels.
        gaze_deg : (float, float)
            Where the eye looks, degrees from the camera (x towards the image's right, y up); the iris moves
            :func:`iris_offset_px` along the eye's axes.

        Returns
        -------
        (x0, y0, x1, y1) or None
            The half-open box written (output pixels); None when the eye is as in the picture.
        """
        gx, gy = iris_offset_px(self.radius_px, *gaze_deg) if self.radius_px > 0.0 else (0.0, 0.0)
        box = _paint_frame(frame, v, vo, self._upper, self._lower, self._rest_up, self._rest_up_out, float(gx),
                           float(gy), self._scale, self._top, self._bot, self._anchor,
                           (1.0 + _LOWER_COVER) * self._sag, self._width * self._mean_scale,
                           self._margin * self._mean_scale, self._lash,
                           self._crop, self._bare, self._origin[0], self._origin[1], self._iris, self._alpha,
                           self._iris_corner[0], self._iris_corner[1], self._axis[0], self._axis[1],
                           self._lid_blur, _PAINTED_LID, self._iris_centre[0],
                           self._iris_centre[1], self.radius_px)
        return None if box[0] < 0 else box
