"""Tests of the piecewise-affine mesh warp."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from imagetalk.render.warp import MeshWarper


def grid_mesh(w: int, h: int, nx: int, ny: int, pad: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """A regular grid from pixel (-pad, -pad) to (w-1+pad, h-1+pad), two triangles per cell."""
    xs = np.linspace(-pad, w - 1.0 + pad, nx)
    ys = np.linspace(-pad, h - 1.0 + pad, ny)
    gx, gy = np.meshgrid(xs, ys)
    verts = np.column_stack([gx.ravel(), gy.ravel()])
    tris = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            b, c, d = a + 1, a + nx, a + nx + 1
            tris += [(a, b, d), (a, d, c)]
    return verts, np.array(tris)


def textured(w: int, h: int, seed: int = 0) -> np.ndarray:
    """Smooth random texture (so bilinear sampling errors stay small)."""
    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (h // 4 + 2, w // 4 + 2, 3), dtype=np.uint8)
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_CUBIC)


def interior(verts: np.ndarray, w: int, h: int) -> np.ndarray:
    """Mask of vertices not on the image border (those may move)."""
    return (verts[:, 0] > 0) & (verts[:, 0] < w - 1) & (verts[:, 1] > 0) & (verts[:, 1] < h - 1)


def reference_warp(
    img: np.ndarray, src: np.ndarray, tgt: np.ndarray, tris: np.ndarray, ids: np.ndarray
) -> np.ndarray:
    """Remap with maps built per pixel in numpy from the triangle ids: the ground truth.

    The float maps go through ``cv2.convertMaps`` because the warper uses
    OpenCV's fixed-point maps (1/32 px); OpenCV 5 samples float maps more finely.
    """
    h, w = ids.shape
    gy, gx = np.mgrid[0:h, 0:w].astype(np.float64)
    mx, my = gx.copy(), gy.copy()
    for t in np.unique(ids[ids >= 0]):
        d = np.c_[tgt[tris[t]], np.ones(3)]
        m = np.linalg.solve(d, src[tris[t]])  # rows: x, y, 1 coefficients
        sel = ids == t
        mx[sel] = m[0, 0] * gx[sel] + m[1, 0] * gy[sel] + m[2, 0]
        my[sel] = m[0, 1] * gx[sel] + m[1, 1] * gy[sel] + m[2, 1]
    m1, m2 = cv2.convertMaps(mx.astype(np.float32), my.astype(np.float32), cv2.CV_16SC2)
    return cv2.remap(img, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


def test_identity_is_exact():
    img = textured(97, 83)
    src, tris = grid_mesh(97, 83, 7, 6)
    warper = MeshWarper(img, src, tris)
    out = warper.warp(src.copy())
    assert np.array_equal(out, img)
    assert warper.last_box is None


def test_identity_rasterized_is_exact():
    # Force every triangle through the scan converter: the inverse affine of an
    # unmoved triangle is the identity up to rounding, which must vanish in the maps.
    img = textured(64, 48)
    src, tris = grid_mesh(64, 48, 5, 4)
    src[interior(src, 64, 48)] += (0.37, -0.21)  # non-integer vertices
    warper = MeshWarper(img, src, tris, static_tol_px=-1.0)
    out = warper.warp(src.copy())
    assert np.array_equal(out, img)


def test_translation_moves_feature():
    w, h = 120, 100
    img = np.full((h, w, 3), 40, np.uint8)
    cv2.circle(img, (60, 50), 4, (250, 250, 250), -1, lineType=cv2.LINE_AA)
    src, tris = grid_mesh(w, h, 13, 11)  # 10 px cells (approximately)
    tgt = src.copy()
    near = np.hypot(src[:, 0] - 60, src[:, 1] - 50) < 22
    shift = np.array([3.25, -2.5])
    tgt[near] += shift
    out = MeshWarper(img, src, tris).warp(tgt)

    def centroid(im: np.ndarray) -> np.ndarray:
        g = im[:, :, 0].astype(np.float64) - 40
        g[g < 0] = 0
        ys, xs = np.mgrid[0 : im.shape[0], 0 : im.shape[1]]
        return np.array([(g * xs).sum() / g.sum(), (g * ys).sum() / g.sum()])

    moved = centroid(out) - centroid(img)
    assert np.allclose(moved, shift, atol=0.05), moved


def test_matches_float_map_reference():
    w, h = 80, 64
    img = textured(w, h, seed=3)
    src, tris = grid_mesh(w, h, 9, 8)
    rng = np.random.default_rng(1)
    tgt = src.copy()
    inner = interior(src, w, h)
    tgt[inner] += rng.uniform(-2.5, 2.5, (inner.sum(), 2))
    warper = MeshWarper(img, src, tris)
    out = warper.warp(tgt)
    ref = reference_warp(img, src, tgt, tris, warper.triangle_ids(tgt))
    diff = np.abs(out.astype(int) - ref.astype(int))
    assert diff.max() <= 1  # float32 rounding of the reference maps may flip a 1/32 step
    assert diff.mean() < 0.01


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_cracks_no_double_coverage(seed):
    w, h = 64, 56
    # Border vertices on the pixel-area boundary, so no pixel centre lies on the
    # hull's edge (which the fill rule would give to nobody).
    src, tris = grid_mesh(w, h, 12, 10, pad=0.5)
    rng = np.random.default_rng(seed)
    tgt = src.copy()
    inner = interior(src, w, h)
    # Small random motion keeps the mesh valid; quarter-pixel steps put many
    # vertices and edges exactly on pixel centres, exercising the tie rule.
    cell = min(w / 11, h / 9)
    tgt[inner] += np.round(rng.uniform(-0.3, 0.3, (inner.sum(), 2)) * cell * 4) / 4
    tgt[inner] = np.where(rng.random((inner.sum(), 1)) < 0.3, np.round(tgt[inner]), tgt[inner])
    warper = MeshWarper(np.zeros((h, w, 3), np.uint8), src, tris)
    ids = warper.triangle_ids(tgt)
    # The hull is the whole image (corners and edges are fixed mesh vertices).
    assert (ids >= 0).all()
    # Exactly once: rasterizing triangles one by one must count each pixel once.
    count = np.zeros((h, w), np.int32)
    for t in range(len(tris)):
        single = MeshWarper(np.zeros((h, w, 3), np.uint8), src, tris[t : t + 1])
        count += single.triangle_ids(tgt) >= 0
    assert (count == 1).all()


def test_static_pixels_bit_identical():
    w, h = 160, 120
    img = textured(w, h, seed=5)
    src, tris = grid_mesh(w, h, 17, 13)
    tgt = src.copy()
    mouth = np.hypot(src[:, 0] - 80, src[:, 1] - 80) < 15
    tgt[mouth] += (1.5, 4.0)
    warper = MeshWarper(img, src, tris)
    out = warper.warp(tgt)
    x0, y0, x1, y1 = warper.last_box
    outside = np.ones((h, w), bool)
    outside[y0:y1, x0:x1] = False
    assert 0 < (~outside).mean() < 0.2
    assert np.array_equal(out[outside], img[outside])
    # Inside the box, pixels of static triangles are also exact.
    moved_t = mouth[tris].any(axis=1)
    ids = warper.triangle_ids(tgt)
    static_px = (ids >= 0) & ~moved_t[np.maximum(ids, 0)]
    assert np.array_equal(out[static_px], img[static_px])
    assert not np.array_equal(out, img)


def test_out_buffer_and_incremental():
    w, h = 96, 80
    img = textured(w, h, seed=7)
    src, tris = grid_mesh(w, h, 9, 9)
    warper = MeshWarper(img, src, tris)
    inner = interior(src, w, h)
    rng = np.random.default_rng(2)
    buf = np.empty_like(img)
    for _ in range(4):
        tgt = src.copy()
        sel = inner & (rng.random(len(src)) < 0.3)
        tgt[sel] += rng.uniform(-3, 3, (sel.sum(), 2))
        fresh = warper.warp(tgt)
        got = warper.warp(tgt, out=buf, incremental=True)
        assert got is buf
        assert np.array_equal(fresh, buf)
    # Back to neutral restores the source exactly.
    warper.warp(src, out=buf, incremental=True)
    assert np.array_equal(buf, img)


def test_degenerate_triangles_do_not_crash():
    w, h = 64, 64
    img = textured(w, h, seed=9)
    src, tris = grid_mesh(w, h, 5, 5)
    tgt = src.copy()
    # Collapse a row of interior vertices onto the row below (closed lips):
    # the triangles between them get zero area.
    row1 = np.isclose(src[:, 1], 15.75) & interior(src, w, h)
    row2 = np.isclose(src[:, 1], 31.5) & interior(src, w, h)
    tgt[row1, 1] = 31.5
    tgt[6] = tgt[7]  # a point-degenerate triangle too
    warper = MeshWarper(img, src, tris)
    out = warper.warp(tgt)
    assert out.shape == img.shape
    ids = warper.triangle_ids(tgt)
    assert row2.any() and (ids >= -1).all()
    # Vertices far outside the image and fold-overs are handled as well.
    tgt2 = src.copy()
    tgt2[12] = (-500.0, 900.0)
    warper.warp(tgt2)
    with pytest.raises(ValueError):
        warper.warp(np.full_like(src, np.nan))


def test_uncovered_pixels_keep_identity():
    w, h = 50, 40
    img = textured(w, h, seed=4)
    src = np.array([[10.0, 10.0], [30.0, 10.0], [20.0, 30.0]])
    tris = np.array([[0, 1, 2]])
    warper = MeshWarper(img, src, tris)
    tgt = src + (4.0, 0.0)
    out = warper.warp(tgt)
    ids = warper.triangle_ids(tgt)
    assert np.array_equal(out[ids < 0], img[ids < 0])
    assert not np.array_equal(out[ids >= 0], img[ids >= 0])


def test_scaled_output():
    w, h = 128, 96
    img = textured(w, h, seed=11)
    src, tris = grid_mesh(w, h, 9, 7)
    warper = MeshWarper(img, src, tris, output_size=(64, 48))
    base = cv2.resize(img, (64, 48), interpolation=cv2.INTER_AREA)
    assert np.array_equal(warper.warp(warper.neutral_target_px), base)
    tgt = warper.neutral_target_px.copy()
    tgt[30] += (1.0, 1.5)
    out = warper.warp(tgt)
    x0, y0, x1, y1 = warper.last_box
    outside = np.ones((48, 64), bool)
    outside[y0:y1, x0:x1] = False
    assert np.array_equal(out[outside], base[outside])
    assert np.abs(out.astype(int) - base.astype(int)).max() > 0
    # Upscaling: a moved region is sampled straight from the source (one resample).
    up = MeshWarper(img, src, tris, output_size=(256, 192))
    tgt = up.neutral_target_px.copy()
    tgt[30] += 2.0
    res = up.warp(tgt)
    assert res.shape == (192, 256, 3)



def test_a_crop_draws_what_the_whole_frame_draws_there():
    w, h = 128, 96
    img = textured(w, h, seed=12)
    src, tris = grid_mesh(w, h, 9, 7)
    crop = (32, 12, 96, 76)  # the moved vertex's triangles cross the crop's edge
    whole, part = MeshWarper(img, src, tris), MeshWarper(img, src, tris, crop_px=crop)
    assert part.output_size == (64, 64)
    assert np.array_equal(part.warp(part.neutral_target_px), img[12:76, 32:96])
    moved = src.copy()
    moved[interior(src, w, h)] += (3.0, -2.0)
    expected = whole.warp(moved)[12:76, 32:96].astype(int)
    got = part.warp(moved - (32, 12)).astype(int)
    assert np.abs(got - expected).max() <= 1  # sampled from beyond the crop, not from a smeared edge
    scaled = MeshWarper(img, src, tris, output_size=(32, 32), crop_px=crop)
    assert np.array_equal(scaled.base, cv2.resize(img[12:76, 32:96], (32, 32), interpolation=cv2.INTER_AREA))
    with pytest.raises(ValueError, match="crop"):
        MeshWarper(img, src, tris, crop_px=(0, 0, 200, 50))


# --------------------------------------------------------------------------- mouth


def lip_polygon(cx: float, cy: float, half_w: float, half_h: float, n: int = 10) -> np.ndarray:
    """Upper inner lip left→right, then lower inner lip right→left."""
    xs = np.linspace(cx - half_w, cx + half_w, n)
    u = (xs - cx) / half_w
    upper = np.column_stack([xs, cy - half_h * (1 - u**2)])
    lower = np.column_stack([xs[::-1][1:-1], (cy + half_h * (1 - u**2))[::-1][1:-1]])
    return np.concatenate([upper, lower])


@pytest.mark.parametrize("shrink", [2, 3, 5])
def test_a_picture_shrunk_much_looks_the_same_where_its_triangles_move(shrink: int) -> None:
    """Fine lines (hair, a drawing's strokes) in a big picture: moved triangles sample a copy shrunk by area,
    so a face that barely moves shows its lines as the still frame does, not broken into dots."""
    size = 96
    w = h = size * shrink
    image = np.full((h, w, 3), 230, np.uint8)
    for k in range(0, w, 3):  # one-pixel lines three pixels apart, and a slanted set across them
        image[:, k] = 20
        cv2.line(image, (k, 0), (k + h // 2, h - 1), (40, 40, 40), 1)
    verts, tris = grid_mesh(w, h, 7, 7)
    warper = MeshWarper(image, verts, tris, output_size=(size, size))
    target = warper.neutral_target_px.copy()
    moving = interior(verts, w, h)
    target[moving] += 0.02  # a fiftieth of a pixel: every inner triangle is redrawn
    frame = warper.warp(target)
    box = warper.last_box
    assert box is not None
    x0, y0, x1, y1 = box
    still = warper.base[y0:y1, x0:x1].astype(np.float64)
    moved = frame[y0:y1, x0:x1].astype(np.float64)
    # Sampled point by point from the full picture, the lines came out 80-95 grey levels off on average.
    assert np.abs(moved - still).mean() < 3.0
    assert np.abs(moved - still).max() < 40
