"""One talking-face frame: mesh warp, then the mouth interior and the eyelids painted in.

:class:`FaceRenderer` is built once per face from plain arrays and then turns
posed vertex positions (source pixels) into frames at the output size:

1. :class:`~imagetalk.render.warp.MeshWarper` warps the neutral image; only
   the dirty box is recomputed and everything outside it is bit-identical to
   the (resized) source.
2. **Mouth** (:mod:`imagetalk.render.mouth`). Where the inner lip contour is
   open, the region between the inner lips is painted: a dark cavity, teeth
   riding on the lips and a tongue for open vowels, in the face's own
   colours; or, if the source mouth is already open, its own interior,
   carried with the lips.
3. **Eyes** (:mod:`imagetalk.render.eyes`, paper §5.4 and its future work).
   The iris moves with the gaze over the picture's own eyeball, and a blink
   covers the eye with the lid instead of squashing it.

All per-pixel work runs in numba kernels over small boxes (the mouth's and each
eye's), with per-column lip and lid lines computed in numpy from a few
vertices (:mod:`imagetalk.render.contours`). Polygon edges are antialiased
analytically: each pixel's coverage is the overlap of its extent with the open
interval between the two contours, averaged over three sub-columns.

Coordinates follow :mod:`imagetalk.render.warp`: pixel centres at integers;
output pixels relate to source pixels by ``(v - (x0, y0) + 0.5) * scale - 0.5``,
``(x0, y0)`` being the corner of the crop the frames show (the origin when none).
Colours are in the image's channel order (the project's frames are RGB).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from imagetalk.render.eyes import Eye
from imagetalk.render.mouth import MouthInterior
from imagetalk.render.warp import MeshWarper

__all__ = ["FaceRenderer", "warm_up"]


# --------------------------------------------------------------------------- public class


class FaceRenderer:
    """Frames of one face: warp, mouth interior, eyes.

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
    brows : sequence of sequences of int, optional
        The lower edge of the brow above each eye (aligned with ``eyes``): a closing lid's skin stretches
        only below it, so no brow hair is drawn into the lid.
    irises : sequence of (((float, float), float) or None), optional
        Each eye's iris centre and radius in image pixels (aligned with ``eyes``); None or missing: that
        eye's iris does not move.
    skull : sequence of int, optional
        Vertices that move with the head but not the jaw (the nose): the upper teeth ride with them.
    output_size : (int, int), optional
        ``(width, height)`` of the frames; defaults to the size of ``crop_px``.
    crop_px : (int, int, int, int), optional
        Half-open ``(x0, y0, x1, y1)`` box of the image the frames show, scaled to
        ``output_size``; the whole image if None. Only the box is drawn.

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
        brows: Sequence[Sequence[int]] = (),
        irises: Sequence[tuple[tuple[float, float], float] | None] = (),
        skull: Sequence[int] = (),
        output_size: tuple[int, int] | None = None,
        crop_px: tuple[int, int, int, int] | None = None,
    ) -> None:
        self._warper = MeshWarper(image, vertices_px, triangles, output_size=output_size, crop_px=crop_px)
        h, w = image.shape[:2]
        x0, y0, x1, y1 = crop_px or (0, 0, w, h)
        # The mouth and the eyelids see the image from the crop's corner on, so their own mapping
        # ``(v + 0.5) * scale - 0.5`` stays origin-free; they never reach above or left of a crop around the face.
        self._origin = np.array([x0, y0], np.float64)
        self._src = np.ascontiguousarray(image[y0:, x0:])
        ow, oh = self._warper.output_size
        self._scale = np.array([ow / (x1 - x0), oh / (y1 - y0)])
        self._neutral = np.asarray(vertices_px, np.float64).reshape(-1, 2) - self._origin
        neutral_out = self._warper.neutral_target_px
        self._mouth = MouthInterior(self._src, self._neutral, inner_lip_upper, inner_lip_lower, outer_lip_upper,
                                    outer_lip_lower, self._scale, neutral_out, skull)
        self._eyes = []
        for index, (upper, lower) in enumerate(eyes):
            iris = irises[index] if index < len(irises) else None
            if iris is not None:
                iris = ((iris[0][0] - x0, iris[0][1] - y0), iris[1])
            self._eyes.append(Eye(self._src, self._neutral, upper, lower, brows[index] if index < len(brows) else (),
                                  self._scale, neutral_out, iris))
        self.last_box: tuple[int, int, int, int] | None = None
        self._asked: tuple | None = None  # what the last frame was drawn from ...
        self._still: np.ndarray | None = None  # ... and a copy of it, once it was asked for twice in a row
        self._painted: tuple[int, int, int, int] | None = None  # what the eyes painted outside the warp's box
        self.opening = 0.0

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
        """Source-pixel positions to output pixels: ``(v - (x0, y0) + 0.5) * scale - 0.5``."""
        return (np.asarray(vertices_px, np.float64) - self._origin + 0.5) * self._scale - 0.5

    def render(self, vertices_px: np.ndarray, out: np.ndarray | None = None,
               incremental: bool = False, tongue_forward: float = 0.0,
               gaze_deg: tuple[float, float] = (0.0, 0.0), depth_px: np.ndarray | None = None) -> np.ndarray:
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
        tongue_forward : float, optional
            0: the tongue lies low in the open mouth; 1: its tip is up behind the
            upper teeth (l, n, d, t).
        gaze_deg : (float, float), optional
            Where the eyes look, degrees from the camera: x towards the image's right, y up.
        depth_px : (V,) float array, optional
            Each vertex's depth (larger is farther, e.g. ``FaceView.depth``): where moved triangles
            overlap, the nearer one is drawn (:meth:`MeshWarper.warp`). None: the mask's order.

        Returns
        -------
        (h, w, 3) uint8 array
            Outside :attr:`last_box` bit-identical to :attr:`base`.
        """
        v = np.asarray(vertices_px, np.float64).reshape(-1, 2)
        asked = (v, float(tongue_forward), tuple(map(float, gaze_deg)), depth_px)
        repeated = out is None and self._asked is not None and _same(self._asked, asked)
        if repeated and self._still is not None:
            return self._still.copy()  # nothing moved (a pause of a still head): copying beats drawing 20x
        vo = self.to_output(v)
        v = v - self._origin  # the mouth's and eyes' coordinates (see __init__)
        if incremental and out is not None and self._painted is not None:
            # The warp restores only its own last box; the eyes may have painted beyond it.
            px0, py0, px1, py1 = self._painted
            out[py0:py1, px0:px1] = self._warper.base[py0:py1, px0:px1]
        frame = self._warper.warp(vo, out=out, incremental=incremental, depth=depth_px)
        box = self._warper.last_box
        self.opening = 0.0 if box is None else self._mouth.paint(frame, v, vo, box, tongue_forward)
        painted = None
        for eye in self._eyes:
            painted = _union(painted, eye.paint(frame, v, vo, gaze_deg))
        self._painted = painted
        self.last_box = _union(box, painted)
        # A frame is kept (a copy: the caller may draw on its own) only once it repeats, so that moving frames
        # cost no copy and a still stretch costs one drawing more than it needs.
        self._still = frame.copy() if repeated else None
        self._asked = tuple(x.copy() if isinstance(x, np.ndarray) else x for x in asked) if out is None else None
        return frame

    # ----------------------------------------------------------------- per frame


def _same(a: tuple, b: tuple) -> bool:
    """Whether two renders' inputs (vertices, tongue, gaze, depth or None) are equal, element by element."""
    return all(x is y or (isinstance(x, np.ndarray) and isinstance(y, np.ndarray) and np.array_equal(x, y))
               or (not isinstance(x, np.ndarray) and not isinstance(y, np.ndarray) and x == y)
               for x, y in zip(a, b, strict=True))


def _union(a: tuple[int, int, int, int] | None, b: tuple[int, int, int, int] | None,
           ) -> tuple[int, int, int, int] | None:
    """The smallest half-open box holding both (either may be None)."""
    if a is None or b is None:
        return a or b
    return min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels now, not on the first frame."""
    img = np.full((48, 48, 3), 128, np.uint8)
    pts = np.array([[8, 20], [16, 16], [24, 15], [32, 16], [40, 20], [16, 24], [24, 25], [32, 24],
                    [0, 0], [47, 0], [0, 47], [47, 47]], np.float64)
    tris = np.array([[0, 1, 5], [1, 2, 6], [1, 6, 5], [2, 3, 6], [3, 7, 6], [3, 4, 7],
                     [8, 9, 2], [8, 0, 10], [9, 11, 4], [10, 11, 4]])
    r = FaceRenderer(img, pts, tris, inner_lip_upper=[0, 1, 2, 3, 4], inner_lip_lower=[0, 5, 6, 7, 4],
                     outer_lip_upper=[0, 1, 2, 3, 4], outer_lip_lower=[0, 5, 6, 7, 4],
                     eyes=[([0, 1, 2, 3, 4], [0, 5, 6, 7, 4])], irises=[((24.0, 20.0), 3.0)])
    moved = pts.copy()
    moved[1:4, 1] += 2.0
    r.render(moved, gaze_deg=(10.0, 5.0))
