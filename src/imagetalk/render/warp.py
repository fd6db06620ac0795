"""Piecewise-affine warp of one image by a triangle mesh (the Talk Mask).

Every frame of the talking face is the neutral image warped so that each mesh
triangle's texture lands on the triangle's new position. The warp is a
*backward* map: for every destination pixel we find the one triangle that
covers it and sample the source image at the inverse-affine position.

How it is made fast on one CPU core:

* A numba scan-converter writes OpenCV fixed-point remap maps
  (``CV_16SC2`` + ``CV_16UC1``) directly, so ``cv2.remap`` does the bilinear
  sampling and no float map has to be converted each frame.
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
from numba import njit

__all__ = ["MeshWarper", "warm_up"]

#: Sub-pixel bits of the integer edge tests. 8 bits keep products of two
#: coordinates far inside int64 for any image size while resolving 1/256 px.
_SUB_BITS = 8
_SUB = 1 << _SUB_BITS

#: OpenCV's remap interpolation table size (``INTER_TAB_SIZE``): fixed-point
#: maps carry 5 fractional bits per axis in the ``CV_16UC1`` map.
_TAB_BITS = 5
_TAB = 1 << _TAB_BITS

#: Fractional bits of the incremental fixed-point span walk.
_ACC_BITS = 16
_ACC = 1 << _ACC_BITS

#: Byte order, for packing an int16 (x, y) pair into one int32 store.
_LITTLE = bool(np.little_endian)

#: Source coordinates are clamped to this magnitude so they fit int16 maps;
#: ``BORDER_REPLICATE`` makes any far-outside sample the edge pixel anyway.
_COORD_LIMIT = 32000.0


# --------------------------------------------------------------------------- numba kernels


@njit(cache=True, nogil=True)
def _edge_span(ax, ay, bx, by, py, xl, xr):
    """Narrow ``[xl, xr]`` to the integer x of row ``py`` inside edge a→b.

    The edge function ``E(p) = dx*(p.y-a.y) - dy*(p.x-a.x)`` is positive
    inside a triangle with positive signed area. A pixel exactly on the edge
    (``E == 0``) is kept only for one of the two edge directions
    (``dy > 0``, or horizontal with ``dx < 0``): the neighbour sharing the edge
    sees it reversed and rejects the pixel, which is the top-left rule.
    All values are fixed-point int64, so the test is exact.
    """
    dx = bx - ax
    dy = by - ay
    bias = 0 if (dy > 0 or (dy == 0 and dx < 0)) else 1
    # Condition: dx*(py-ay) - dy*(x*SUB - ax) - bias >= 0, linear in x.
    c = dx * (py - ay) + dy * ax - bias
    if dy == 0:
        if c < 0:
            return 1, 0  # whole row outside: return an empty span
        return xl, xr
    step = dy * _SUB
    # Integer division is slow; estimate the boundary with a float division,
    # then settle it with exact integer tests (at most a step or two).
    est = np.int64(np.floor(c / step))
    if dy > 0:
        # Largest x with c - step*x >= 0.
        while c - step * (est + 1) >= 0:
            est += 1
        while c - step * est < 0:
            est -= 1
        if est < xr:
            xr = est
    else:
        # Smallest x with c - step*x >= 0 (step < 0).
        while c - step * (est - 1) >= 0:
            est -= 1
        while c - step * est < 0:
            est += 1
        if est > xl:
            xl = est
    return xl, xr


@njit(cache=True, nogil=True)
def _fixed(v):
    """Round a pixel coordinate to the fixed-point grid of the edge tests."""
    return np.int64(np.floor(v * _SUB + 0.5))


@njit(cache=True, nogil=True)
def _pack(ix, iy):
    """One ``CV_16SC2`` map entry (x, y int16 pair) as a single int32 store."""
    if _LITTLE:
        return np.int32(((iy & 0xFFFF) << 16) | (ix & 0xFFFF))
    return np.int32(((ix & 0xFFFF) << 16) | (iy & 0xFFFF))


@njit(cache=True, nogil=True)
def _fixed_triangle(tgt, tris, t):
    """Triangle ``t``'s vertex ids and fixed-point corners, ordered so its edge functions are positive inside.

    A fold-over or clockwise triangle has two corners swapped, so both the
    warp and the id raster see every triangle counter-clockwise.
    """
    i0 = tris[t, 0]
    i1 = tris[t, 1]
    i2 = tris[t, 2]
    X0 = _fixed(tgt[i0, 0])
    Y0 = _fixed(tgt[i0, 1])
    X1 = _fixed(tgt[i1, 0])
    Y1 = _fixed(tgt[i1, 1])
    X2 = _fixed(tgt[i2, 0])
    Y2 = _fixed(tgt[i2, 1])
    if (X1 - X0) * (Y2 - Y0) - (Y1 - Y0) * (X2 - X0) < 0:
        return i0, i2, i1, X0, Y0, X2, Y2, X1, Y1
    return i0, i1, i2, X0, Y0, X1, Y1, X2, Y2


@njit(cache=True, nogil=True)
def _fill_box(tgt, src, tris, moved, x0, y0, x1, y1, identity, map1, map2, mask):
    """Write fixed-point remap maps for the box ``[x0, x1) x [y0, y1)``.

    Every box pixel starts as the identity map (sample the source at the same
    place), then each moved triangle overwrites the pixels it covers with its
    inverse affine. Static triangles are never rasterized: their map is the
    identity already, which makes their pixels bit-identical to the source.

    Parameters
    ----------
    tgt, src : (V, 2) float64
        Destination and source vertex positions in pixels.
    tris : (T, 3) int64
        Vertex indices.
    moved : (M,) int64
        Indices of the triangles to rasterize.
    x0, y0, x1, y1 : int
        The box in destination pixels, half-open.
    identity : bool
        Write the identity map for unmoved pixels (unscaled warps); else zeros.
    map1 : (bh, bw) int32
        The ``CV_16SC2`` map viewed as one int32 per pixel (x, y int16 pair),
        so each pixel costs one store; written.
    map2 : (bh, bw) uint16
        Interpolation table index ``fy * 32 + fx``, written.
    mask : (bh, bw) uint8
        1 where a moved triangle covers the pixel, else 0; written.
    """
    bh = y1 - y0
    bw = x1 - x0
    # Identity for every pixel first: uncovered or static pixels keep the source.
    # Unscaled, that is the pixel's own integer position with zero fraction,
    # which cv2.remap reproduces bit-exactly. Scaled, the caller takes those
    # pixels from the cached resize (mask == 0), so any valid position will do.
    for r in range(bh):
        row1 = map1[r]
        row2 = map2[r]
        rowm = mask[r]
        yy = np.int64(y0 + r) if identity else np.int64(0)
        for c in range(bw):
            row1[c] = _pack(np.int64(x0 + c) if identity else np.int64(0), yy)
            row2[c] = 0
            rowm[c] = 0

    lim = _COORD_LIMIT
    for k in range(moved.shape[0]):
        i0, i1, i2, X0, Y0, X1, Y1, X2, Y2 = _fixed_triangle(tgt, tris, moved[k])
        if (X1 - X0) * (Y2 - Y0) == (Y1 - Y0) * (X2 - X0):
            continue  # degenerate (e.g. closed lips): covers no pixel centre

        # Inverse affine dst -> src via barycentric coordinates in float64.
        t0x = tgt[i0, 0]
        t0y = tgt[i0, 1]
        e1x = tgt[i1, 0] - t0x
        e1y = tgt[i1, 1] - t0y
        e2x = tgt[i2, 0] - t0x
        e2y = tgt[i2, 1] - t0y
        det = e1x * e2y - e1y * e2x
        if det == 0.0:
            continue
        inv = 1.0 / det
        dudx = e2y * inv
        dudy = -e2x * inv
        dvdx = -e1y * inv
        dvdy = e1x * inv
        s0x = src[i0, 0]
        s0y = src[i0, 1]
        f1x = src[i1, 0] - s0x
        f1y = src[i1, 1] - s0y
        f2x = src[i2, 0] - s0x
        f2y = src[i2, 1] - s0y
        ax = f1x * dudx + f2x * dvdx
        bx = f1x * dudy + f2x * dvdy
        cx = s0x - ax * t0x - bx * t0y
        ay = f1y * dudx + f2y * dvdx
        by = f1y * dudy + f2y * dvdy
        cy = s0y - ay * t0x - by * t0y
        # Per-pixel step along x in 1/32 px as 48.16 fixed point.
        dfx = np.int64(np.floor(ax * (_TAB * _ACC) + 0.5))
        dfy = np.int64(np.floor(ay * (_TAB * _ACC) + 0.5))

        # Rows whose pixel centres can be inside, clipped to the box.
        ymin = max(-((-min(Y0, min(Y1, Y2))) // _SUB), y0)  # ceil
        ymax = min(max(Y0, max(Y1, Y2)) // _SUB, y1 - 1)  # floor
        xmin = max(-((-min(X0, min(X1, X2))) // _SUB), x0)
        xmax = min(max(X0, max(X1, X2)) // _SUB, x1 - 1)
        for y in range(ymin, ymax + 1):
            py = np.int64(y) * _SUB
            xl, xr = _edge_span(X0, Y0, X1, Y1, py, xmin, xmax)
            xl, xr = _edge_span(X1, Y1, X2, Y2, py, xl, xr)
            xl, xr = _edge_span(X2, Y2, X0, Y0, py, xl, xr)
            if xl > xr:
                continue
            row1 = map1[y - y0]
            row2 = map2[y - y0]
            rowm = mask[y - y0]
            sx = ax * xl + bx * y + cx
            sy = ay * xl + by * y + cy
            ex = sx + ax * (xr - xl)
            ey = sy + ay * (xr - xl)
            if min(sx, ex) > -lim and max(sx, ex) < lim and min(sy, ey) > -lim and max(sy, ey) < lim:
                # Fast path: integer adds only. The drift of the rounded step
                # over a span stays far below one 1/32 px step.
                fx = np.int64(np.floor((sx * _TAB + 0.5) * _ACC))
                fy = np.int64(np.floor((sy * _TAB + 0.5) * _ACC))
                for c in range(xl - x0, xr - x0 + 1):
                    qx = fx >> _ACC_BITS
                    qy = fy >> _ACC_BITS
                    row1[c] = _pack(qx >> _TAB_BITS, qy >> _TAB_BITS)
                    row2[c] = ((qy & (_TAB - 1)) << _TAB_BITS) | (qx & (_TAB - 1))
                    rowm[c] = 1
                    fx += dfx
                    fy += dfy
            else:
                for x in range(xl, xr + 1):
                    # Clamp so the integer part fits int16; BORDER_REPLICATE
                    # makes any far-outside sample the edge pixel anyway.
                    qx = np.int64(np.floor(min(max(ax * x + bx * y + cx, -lim), lim) * _TAB + 0.5))
                    qy = np.int64(np.floor(min(max(ay * x + by * y + cy, -lim), lim) * _TAB + 0.5))
                    c = x - x0
                    row1[c] = _pack(qx >> _TAB_BITS, qy >> _TAB_BITS)
                    row2[c] = ((qy & (_TAB - 1)) << _TAB_BITS) | (qx & (_TAB - 1))
                    rowm[c] = 1


@njit(cache=True, nogil=True)
def _raster_ids(tgt, tris, ids):
    """Write into ``ids`` the index of the triangle covering each pixel centre.

    Uses the same exact edge tests as :func:`_fill_box`, so the ids show which
    triangle the warp used for every pixel. Later triangles win on fold-overs.
    """
    h = ids.shape[0]
    w = ids.shape[1]
    for t in range(tris.shape[0]):
        _, _, _, X0, Y0, X1, Y1, X2, Y2 = _fixed_triangle(tgt, tris, t)
        if (X1 - X0) * (Y2 - Y0) == (Y1 - Y0) * (X2 - X0):
            continue
        ymin = max(-((-min(Y0, min(Y1, Y2))) // _SUB), 0)
        ymax = min(max(Y0, max(Y1, Y2)) // _SUB, h - 1)
        xmin = max(-((-min(X0, min(X1, X2))) // _SUB), 0)
        xmax = min(max(X0, max(X1, X2)) // _SUB, w - 1)
        for y in range(ymin, ymax + 1):
            py = np.int64(y) * _SUB
            xl, xr = _edge_span(X0, Y0, X1, Y1, py, xmin, xmax)
            xl, xr = _edge_span(X1, Y1, X2, Y2, py, xl, xr)
            xl, xr = _edge_span(X2, Y2, X0, Y0, py, xl, xr)
            for x in range(xl, xr + 1):
                ids[y, x] = t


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
    w.triangle_ids(tgt)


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
    static_tol_px : float, optional
        A vertex is static when its target is within this distance (per axis)
        of its neutral output position. Static triangles are copied, not resampled.

    Attributes
    ----------
    neutral_target_px : (V, 2) float64 array
        The target positions that reproduce the (resized) source exactly:
        ``source_px`` itself, or ``(source_px + 0.5) * scale - 0.5`` when scaled
        (pixel-centre-aligned, like ``cv2.resize``).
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

        if output_size is None:
            output_size = (self._src_w, self._src_h)
        self._out_w, self._out_h = int(output_size[0]), int(output_size[1])
        self._scaled = (self._out_w, self._out_h) != (self._src_w, self._src_h)
        if self._scaled:
            sx = self._out_w / self._src_w
            sy = self._out_h / self._src_h
            self.neutral_target_px = np.column_stack(
                [(self._source[:, 0] + 0.5) * sx - 0.5, (self._source[:, 1] + 0.5) * sy - 0.5]
            )
            shrink = self._out_w * self._out_h < self._src_w * self._src_h
            interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
            self._base = cv2.resize(self._src_img, (self._out_w, self._out_h), interpolation=interp)
        else:
            self.neutral_target_px = self._source.copy()
            self._base = self._src_img
        self.neutral_target_px.setflags(write=False)

        # Flat buffers sized for the whole frame; each frame takes a contiguous
        # prefix shaped to its box, so nothing is allocated per frame.
        n = self._out_w * self._out_h
        self._map1_buf = np.empty(n, np.int32)  # viewed as int16 pairs for OpenCV
        self._map2_buf = np.empty(n, np.uint16)
        self._mask_buf = np.empty(n, np.uint8)
        self._tmp_buf = np.empty(n * 3, np.uint8)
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
        vids = np.unique(self._tris[moved_t])
        # Old place: pixels there were covered by these triangles and are now
        # covered by others (or nobody); new place: covered by them now.
        pts = np.concatenate([tgt[vids], self.neutral_target_px[vids]])
        lo = np.floor(pts.min(axis=0)).astype(np.int64) - 1  # 1 px guard margin
        hi = np.ceil(pts.max(axis=0)).astype(np.int64) + 2
        x0 = int(max(lo[0], 0))
        y0 = int(max(lo[1], 0))
        x1 = int(min(hi[0], self._out_w))
        y1 = int(min(hi[1], self._out_h))
        if x0 >= x1 or y0 >= y1:
            return moved_t, None
        return moved_t.astype(np.int64), (x0, y0, x1, y1)

    # ----------------------------------------------------------------- API

    def warp(
        self, target_px: np.ndarray, out: np.ndarray | None = None, incremental: bool = False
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

        Returns
        -------
        (h, w, 3) uint8 array
            ``out`` or the new frame. Pixels of static triangles and pixels
            outside :attr:`last_box` are bit-identical to :attr:`base`.
        """
        tgt = self._check_target(target_px)
        moved_t, box = self._dirty(tgt)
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
        _fill_box(tgt, self._source, self._tris, moved_t, x0, y0, x1, y1, not self._scaled, map1, map2, mask)
        cv2.remap(
            self._src_img,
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
            np.copyto(region, tmp, where=mask.view(bool)[:, :, None])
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
