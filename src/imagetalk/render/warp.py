"""Piecewise-affine warp of one image by a triangle mesh (the Talk Mask).

Every frame of the talking face is the neutral image warped so that each mesh
triangle's texture lands on the triangle's new position. The warp is a
*backward* map: for every destination pixel we find the one triangle that
covers it and sample the source image at the inverse-affine position.

How it is made fast on one CPU core:

* A numba scan-converter (:mod:`imagetalk.render.raster`) writes OpenCV
  fixed-point remap maps (``CV_16SC2`` + ``CV_16UC1``) directly, so
  ``cv2.remap`` does the bilinear sampling and no float map has to be
  converted each frame.
* Only the *dirty box* is recomputed: the bounding box of every triangle with a
  moved vertex, at both its neutral and its new position. Static triangles are
  the identity map, so everything outside the box is the source image, copied.
  With a guard ring of fixed vertices a mouth motion touches 8-15 % of a frame.
* Triangle edges are tested in exact integer arithmetic (8 sub-pixel bits)
  with a top-left fill rule, so a pixel centre on a shared edge or vertex
  belongs to exactly one triangle: no cracks and no double coverage.

Pixel convention: a pixel's centre is at integer coordinates (OpenCV's remap
convention), so the pixel at row ``y``, column ``x`` is the point ``(x, y)``.
The warp is channel-order agnostic (RGB or BGR in, same order out).
"""

from __future__ import annotations

import cv2
import numpy as np

from imagetalk.render.raster import _depth_keys, _fill_box, _raster_ids

__all__ = ["MeshWarper", "warm_up"]

#: Moved triangles of a picture shrunk more than this many times (per side) sample a copy shrunk by area.
_PREFILTER_ABOVE = 1.25


def warm_up() -> None:
    """Compile (or load from numba's on-disk cache) the kernels now.

    Call once at start-up so the first rendered frame is not slow; otherwise
    the first :meth:`MeshWarper.warp` pays the one-off cost.
    """
    img = np.zeros((8, 8, 3), np.uint8)
    src = np.array([[0.0, 0.0], [7.0, 0.0], [0.0, 7.0], [7.0, 7.0]])
    tris = np.array([[0, 1, 2], [1, 3, 2]])
    w = MeshWarper(img, src, tris)
    tgt = src.copy()
    tgt[3] = (6.0, 6.0)
    w.warp(tgt)
    w.warp(tgt, depth=np.zeros(len(src)))
    w.triangle_ids(tgt)


def _check_crop(crop_px: tuple[int, int, int, int] | None, width: int, height: int) -> tuple[int, int, int, int]:
    """The crop box as four ints, the whole ``width`` x ``height`` image if ``None``."""
    if crop_px is None:
        return 0, 0, width, height
    x0, y0, x1, y1 = (int(v) for v in crop_px)
    if not (0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height):
        raise ValueError(f"crop {crop_px} is not inside the {width}x{height} image")
    return x0, y0, x1, y1


# --------------------------------------------------------------------------- public class


class MeshWarper:
    """Warp one image by moving the vertices of a fixed triangle mesh.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        The neutral image. It is copied, so later changes to it do not leak in.
    source_px : (V, 2) float array
        Neutral vertex positions in source pixels; may lie outside the image.
    triangles : (T, 3) int array
        Vertex indices; the topology is fixed for the warper's life.
    output_size : (int, int), optional
        ``(width, height)`` of the rendered frames. Defaults to the image size.
        With another size, target positions are in output pixels and moved
        triangles are resampled once, straight from the full-resolution source;
        static regions are a resize of the source cached once.
    crop_px : (int, int, int, int), optional
        Half-open ``(x0, y0, x1, y1)`` box of the source that the frames show (the whole
        image if None), scaled to ``output_size`` (default: the box's own size). Moved
        triangles still sample the whole source, so a triangle that crosses the box's
        edge is drawn from the pixels beyond it, not from a smeared edge row.
    static_tol_px : float, optional
        A vertex is static when its target is within this distance (per axis)
        of its neutral output position. Static triangles are copied, not resampled.

    Attributes
    ----------
    neutral_target_px : (V, 2) float64 array
        The target positions that reproduce the (cropped, resized) source exactly:
        ``source_px`` itself, or ``(source_px - (x0, y0) + 0.5) * scale - 0.5`` when
        cropped or scaled (pixel-centre-aligned, like ``cv2.resize``).
    last_box : tuple of int or None
        ``(x0, y0, x1, y1)`` half-open dirty box of the last :meth:`warp`,
        None when nothing moved.

    Notes
    -----
    Not thread safe: the map buffers are reused between frames.
    """

    def __init__(
        self,
        image: np.ndarray,
        source_px: np.ndarray,
        triangles: np.ndarray,
        output_size: tuple[int, int] | None = None,
        static_tol_px: float = 1e-6,
        crop_px: tuple[int, int, int, int] | None = None,
    ) -> None:
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
            raise ValueError(f"image must be HxWx3 uint8, got {image.shape} {image.dtype}")
        self._src_img = np.ascontiguousarray(image).copy()
        self._src_h, self._src_w = image.shape[:2]
        self._source = np.ascontiguousarray(source_px, dtype=np.float64).reshape(-1, 2)
        # int64 everywhere so the kernels compile once for one signature.
        self._tris = np.ascontiguousarray(triangles, dtype=np.int64).reshape(-1, 3)
        if self._tris.size and (self._tris.min() < 0 or self._tris.max() >= len(self._source)):
            raise ValueError("triangle index out of range")
        self._tol = float(static_tol_px)
        # Each triangle's winding at rest (+1 or -1; 0 if flat): a triangle whose winding flips has folded.
        a, b, c = (self._source[self._tris[:, k]] for k in range(3))
        self._winding = np.sign((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))

        x0, y0, x1, y1 = _check_crop(crop_px, self._src_w, self._src_h)
        if output_size is None:
            output_size = (x1 - x0, y1 - y0)
        self._out_w, self._out_h = int(output_size[0]), int(output_size[1])
        whole = (x0, y0, x1, y1) == (0, 0, self._src_w, self._src_h)
        # A crop is drawn like a resize even at scale 1: unmoved pixels come from the cached base.
        self._scaled = not whole or (self._out_w, self._out_h) != (self._src_w, self._src_h)
        if self._scaled:
            sx = self._out_w / (x1 - x0)
            sy = self._out_h / (y1 - y0)
            self.neutral_target_px = np.column_stack(
                [(self._source[:, 0] - x0 + 0.5) * sx - 0.5, (self._source[:, 1] - y0 + 0.5) * sy - 0.5]
            )
            region = self._src_img[y0:y1, x0:x1]
            shrink = self._out_w * self._out_h < region.shape[0] * region.shape[1]
            interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
            self._base = cv2.resize(region, (self._out_w, self._out_h), interpolation=interp)
        else:
            sx = sy = 1.0
            self.neutral_target_px = self._source.copy()
            self._base = self._src_img
        # What moved triangles sample. A bilinear sample of a picture shrunk much more than 1.25 times skips
        # pixels: thin lines break into dots and hair shimmers as the head turns, and the moved face looks
        # sharper than the still one around it. So they sample a copy shrunk by area to the frame's own scale,
        # the same filter as the still pixels' base.
        self._sample_img, self._sample_source = self._src_img, self._source
        if self._scaled and min(sx, sy) < 1.0 / _PREFILTER_ABOVE:
            self._sample_img = cv2.resize(self._src_img, None, fx=sx, fy=sy, interpolation=cv2.INTER_AREA)
            self._sample_source = (self._source + 0.5) * np.array([sx, sy]) - 0.5
        self.neutral_target_px.setflags(write=False)

        # Flat buffers sized for the whole frame; each frame takes a contiguous
        # prefix shaped to its box, so nothing is allocated per frame.
        n = self._out_w * self._out_h
        self._map1_buf = np.empty(n, np.int32)  # viewed as int16 pairs for OpenCV
        self._map2_buf = np.empty(n, np.uint16)
        self._mask_buf = np.empty(n, np.uint8)
        self._tmp_buf = np.empty(n * 3, np.uint8)
        self._key_buf = np.empty(len(self._tris), np.float64)
        self.last_box: tuple[int, int, int, int] | None = None
        self._last_out: np.ndarray | None = None

    # ----------------------------------------------------------------- helpers

    @property
    def output_size(self) -> tuple[int, int]:
        """``(width, height)`` of the rendered frames."""
        return self._out_w, self._out_h

    @property
    def base(self) -> np.ndarray:
        """The static frame (the source, or its cached resize); read-only view."""
        v = self._base.view()
        v.setflags(write=False)
        return v

    def _check_target(self, target_px: np.ndarray) -> np.ndarray:
        tgt = np.ascontiguousarray(target_px, dtype=np.float64).reshape(-1, 2)
        if tgt.shape != self._source.shape:
            raise ValueError(f"target has {tgt.shape[0]} vertices, mesh has {self._source.shape[0]}")
        if not np.isfinite(tgt).all():
            raise ValueError("target positions must be finite")
        return tgt

    def _dirty(self, tgt: np.ndarray) -> tuple[np.ndarray, tuple[int, int, int, int] | None]:
        """Moved triangles and the half-open box covering their old and new places."""
        moved_v = (np.abs(tgt - self.neutral_target_px) > self._tol).any(axis=1)
        moved_t = np.flatnonzero(moved_v[self._tris].any(axis=1))
        if moved_t.size == 0:
            return moved_t, None
        # The corners of the moved triangles (a mask, not np.unique: no sort of the corners each frame).
        corners = np.zeros(len(tgt), bool)
        corners[self._tris[moved_t]] = True
        # Old place: pixels there were covered by these triangles and are now
        # covered by others (or nobody); new place: covered by them now.
        new, old = tgt[corners], self.neutral_target_px[corners]
        lo = np.floor(np.minimum(new.min(axis=0), old.min(axis=0))).astype(np.int64) - 1  # 1 px guard margin
        hi = np.ceil(np.maximum(new.max(axis=0), old.max(axis=0))).astype(np.int64) + 2
        x0 = int(max(lo[0], 0))
        y0 = int(max(lo[1], 0))
        x1 = int(min(hi[0], self._out_w))
        y1 = int(min(hi[1], self._out_h))
        if x0 >= x1 or y0 >= y1:
            return moved_t, None
        return moved_t.astype(np.int64), (x0, y0, x1, y1)

    def _far_to_near(self, moved_t: np.ndarray, tgt: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """``moved_t`` in the painter's order: folded triangles first, then far to near by mean depth.

        A folded triangle (turned clockwise at ``tgt``) shows the surface's back, which the front that
        folded over it hides: drawn first, it shows only where nothing else covers its pixels.
        """
        z = np.ascontiguousarray(depth, np.float64).reshape(-1)
        if z.shape != (len(self._source),):
            raise ValueError(f"depth has {z.size} values, mesh has {len(self._source)} vertices")
        # Farthest first by the sum of the corners' depths (it orders as the mean does), the folded before
        # all (flat at rest or now counts as not folded); a stable sort keeps the mesh's order between ties.
        keys = self._key_buf[: len(moved_t)]
        _depth_keys(tgt, self._tris, moved_t, self._winding, z, keys)
        order = np.argsort(keys, kind="stable")
        return np.ascontiguousarray(moved_t[order])

    # ----------------------------------------------------------------- API

    def warp(
        self, target_px: np.ndarray, out: np.ndarray | None = None, incremental: bool = False,
        depth: np.ndarray | None = None,
    ) -> np.ndarray:
        """Render the image with the mesh vertices at ``target_px``.

        Parameters
        ----------
        target_px : (V, 2) float array
            New vertex positions in output pixels.
        out : (h, w, 3) uint8 array, optional
            Where to write the frame (must be C-contiguous); a new array if None.
        incremental : bool, optional
            Only with ``out``: promise that ``out`` still holds this warper's
            previous frame, changed by the caller at most inside the previous
            :attr:`last_box`. Then only the previous and the new box are
            rewritten instead of the whole frame (saves a full-frame copy).
        depth : (V,) float array, optional
            Each vertex's depth, larger is farther. The moved triangles are then
            drawn far to near (by their corners' mean depth), so where two
            overlap the nearer one shows. Where none overlap this changes no
            pixel: the fill rule gives each pixel centre to exactly one
            triangle, whatever the order. None: the mesh's own order.

        Returns
        -------
        (h, w, 3) uint8 array
            ``out`` or the new frame. Pixels of static triangles and pixels
            outside :attr:`last_box` are bit-identical to :attr:`base`.
        """
        tgt = self._check_target(target_px)
        moved_t, box = self._dirty(tgt)
        if depth is not None and box is not None:
            moved_t = self._far_to_near(moved_t, tgt, depth)
        shape = (self._out_h, self._out_w, 3)

        if out is None:
            out = self._base.copy()
        else:
            if out.shape != shape or out.dtype != np.uint8 or not out.flags.c_contiguous:
                raise ValueError(f"out must be a C-contiguous uint8 array of shape {shape}")
            prev = self.last_box
            if incremental and out is self._last_out:
                # Restore only what the previous frame changed.
                if prev is not None:
                    px0, py0, px1, py1 = prev
                    out[py0:py1, px0:px1] = self._base[py0:py1, px0:px1]
            else:
                np.copyto(out, self._base)
        self._last_out = out
        self.last_box = box
        if box is None:
            return out

        x0, y0, x1, y1 = box
        bh, bw = y1 - y0, x1 - x0
        map1 = self._map1_buf[: bh * bw].reshape(bh, bw)
        map2 = self._map2_buf[: bh * bw].reshape(bh, bw)
        mask = self._mask_buf[: bh * bw].reshape(bh, bw)
        tmp = self._tmp_buf[: bh * bw * 3].reshape(bh, bw, 3)
        _fill_box(tgt, self._sample_source, self._tris, moved_t, x0, y0, x1, y1, not self._scaled, map1, map2, mask)
        cv2.remap(
            self._sample_img,
            map1.view(np.int16).reshape(bh, bw, 2),
            map2,
            cv2.INTER_LINEAR,
            dst=tmp,
            borderMode=cv2.BORDER_REPLICATE,
        )
        region = out[y0:y1, x0:x1]
        if self._scaled:
            # Identity pixels must show the cached resize (INTER_AREA when
            # shrinking), not a bilinear sample, so only moved pixels are taken.
            # In place; np.copyto(where=) took 2.3 ms against 0.02 on a 422 x 450 box.
            cv2.copyTo(tmp, mask, region)
        else:
            # Unscaled identity maps sample integer positions with zero
            # fraction, which OpenCV reproduces exactly: a plain copy is right.
            region[...] = tmp
        return out

    def triangle_ids(self, target_px: np.ndarray) -> np.ndarray:
        """Which triangle covers each output pixel centre.

        Parameters
        ----------
        target_px : (V, 2) float array
            Vertex positions in output pixels.

        Returns
        -------
        (h, w) int32 array
            Triangle index per pixel, -1 where no triangle covers the pixel.
            Uses the same exact edge rule as :meth:`warp`.
        """
        tgt = self._check_target(target_px)
        ids = np.full((self._out_h, self._out_w), -1, np.int32)
        _raster_ids(tgt, self._tris, ids)
        return ids
