"""The numba kernels of the mesh warp: exact triangle rasterization into OpenCV fixed-point remap maps.

:class:`~imagetalk.render.warp.MeshWarper` calls :func:`_fill_box` once a
frame and lets ``cv2.remap`` sample the source through the maps it writes.

* Triangle edges are tested in exact integer arithmetic (8 sub-pixel bits)
  with a top-left fill rule, so a pixel centre on a shared edge or vertex
  belongs to exactly one triangle: no cracks and no double coverage.
* The maps are OpenCV's fixed-point ones (``CV_16SC2`` + ``CV_16UC1``), written
  directly, so no float map has to be converted each frame; along a span the
  source position advances by integer adds only.

Pixel convention: a pixel's centre is at integer coordinates (OpenCV's remap
convention), so the pixel at row ``y``, column ``x`` is the point ``(x, y)``.
"""

from __future__ import annotations

import numpy as np

from imagetalk.render._numba import njit

__all__: list[str] = []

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


@njit(cache=True, nogil=True, inline="always")
def _fill_identity(map1, map2, mask, x0, y0, x1, y1, identity):
    """Start every pixel of the box as the identity map, uncovered (``mask`` 0).

    Unscaled, that is the pixel's own integer position with zero fraction,
    which cv2.remap reproduces bit-exactly. Scaled, the caller takes those
    pixels from the cached resize (mask == 0), so any valid position will do.
    """
    for r in range(y1 - y0):
        row1 = map1[r]
        row2 = map2[r]
        rowm = mask[r]
        yy = np.int64(y0 + r) if identity else np.int64(0)
        for c in range(x1 - x0):
            row1[c] = _pack(np.int64(x0 + c) if identity else np.int64(0), yy)
            row2[c] = 0
            rowm[c] = 0


@njit(cache=True, nogil=True, inline="always")
def _inverse_affine(tgt, src, i0, i1, i2):
    """The affine map from destination to source pixels of triangle ``(i0, i1, i2)``, via barycentrics.

    Returns ``(ok, (ax, bx, cx, ay, by, cy))``: the source point of the
    destination pixel ``(x, y)`` is ``(ax*x + bx*y + cx, ay*x + by*y + cy)``;
    ``ok`` is False when the destination triangle has no area in float64.
    """
    t0x = tgt[i0, 0]
    t0y = tgt[i0, 1]
    e1x = tgt[i1, 0] - t0x
    e1y = tgt[i1, 1] - t0y
    e2x = tgt[i2, 0] - t0x
    e2y = tgt[i2, 1] - t0y
    det = e1x * e2y - e1y * e2x
    if det == 0.0:
        return False, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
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
    return True, (ax, bx, cx, ay, by, cy)


@njit(cache=True, nogil=True, inline="always")
def _write_span(row1, row2, rowm, x0, xl, xr, y, affine, dfx, dfy):
    """Map entries of the pixels ``xl .. xr`` of row ``y`` (``x0`` is the box's first column).

    ``affine`` is from :func:`_inverse_affine`; ``dfx``, ``dfy`` its per-pixel
    step along x in 1/32 px as 48.16 fixed point.
    """
    ax, bx, cx, ay, by, cy = affine
    lim = _COORD_LIMIT
    sx = ax * xl + bx * y + cx
    sy = ay * xl + by * y + cy
    ex = sx + ax * (xr - xl)
    ey = sy + ay * (xr - xl)
    if min(sx, ex) > -lim and max(sx, ex) < lim and min(sy, ey) > -lim and max(sy, ey) < lim:
        # Fast path: integer adds only. The drift of the rounded step
        # over a span stays far below one 1/32 px step.
        fx = np.int64(np.floor((sx * _TAB + 0.5) * _ACC))
        fy = np.int64(np.floor((sy * _TAB + 0.5) * _ACC))
        # Unsigned columns: numba then drops its negative-index wraparound test from every store, which
        # took a fifth of the walk (the span is inside the box, so the columns are never negative).
        first = np.uint64(xl - x0)
        for k in range(np.uint64(xr - xl + 1)):
            c = first + np.uint64(k)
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
    # Identity for every pixel first: uncovered or static pixels keep the source.
    _fill_identity(map1, map2, mask, x0, y0, x1, y1, identity)
    for k in range(moved.shape[0]):
        i0, i1, i2, X0, Y0, X1, Y1, X2, Y2 = _fixed_triangle(tgt, tris, moved[k])
        if (X1 - X0) * (Y2 - Y0) == (Y1 - Y0) * (X2 - X0):
            continue  # degenerate (e.g. closed lips): covers no pixel centre
        ok, affine = _inverse_affine(tgt, src, i0, i1, i2)
        if not ok:
            continue
        # Per-pixel step along x in 1/32 px as 48.16 fixed point.
        dfx = np.int64(np.floor(affine[0] * (_TAB * _ACC) + 0.5))
        dfy = np.int64(np.floor(affine[3] * (_TAB * _ACC) + 0.5))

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
            _write_span(map1[y - y0], map2[y - y0], mask[y - y0], x0, xl, xr, y, affine, dfx, dfy)


@njit(cache=True, nogil=True)
def _depth_keys(tgt, tris, moved, winding, depth, keys):
    """Write each moved triangle's painter's key into ``keys``: minus the sum of its corners' depths (the
    farthest smallest), or ``-inf`` where its winding at ``tgt`` is the opposite of ``winding`` (folded).

    The warp sorts by it (:meth:`~imagetalk.render.warp.MeshWarper.warp`); in numpy the same took five
    times as long, mostly in fancy indexing.
    """
    for k in range(moved.shape[0]):
        t = moved[k]
        i0 = tris[t, 0]
        i1 = tris[t, 1]
        i2 = tris[t, 2]
        area = ((tgt[i1, 0] - tgt[i0, 0]) * (tgt[i2, 1] - tgt[i0, 1])
                - (tgt[i1, 1] - tgt[i0, 1]) * (tgt[i2, 0] - tgt[i0, 0]))
        if area * winding[t] < 0.0:
            keys[k] = -np.inf
        else:
            keys[k] = -(depth[i0] + depth[i1] + depth[i2])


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

