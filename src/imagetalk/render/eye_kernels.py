"""The eyes' numba kernels: one eye's lines in a frame, and its pixels (see :mod:`imagetalk.render.eyes`).

:func:`_paint_frame` is all of one eye's per-frame work in a single call: from the posed lid vertices the
lid's closure and per-column lines (:func:`_geometry`), then every pixel of the eye's box (:func:`_paint`).
The web page's ``web/static/eyes.js`` repeats these formulas; a change here is a change there.
"""

from __future__ import annotations

import numpy as np

from imagetalk.render._numba import njit
from imagetalk.render.contours import _overlap, _sample

__all__: list[str] = []


@njit(cache=True, nogil=True, inline="always")
def _sample_at(img, ox, oy, x, y):
    return _sample(img, x - ox, y - oy)


# One numba kernel for every pixel of the eye: split, its per-pixel calls would not inline.
@njit(cache=True, nogil=True)
def _paint(out, x0, y0, y1, anchor3, edge3, bot3, low3, edge0, m, band, lash_w, lash, lash_a, shut,
           crop, bare, ox, oy, iris, alpha, ix, iy, lid_blur, bot0, below, lash_along, keep):
    """Paint one eye over columns ``x0 .. x0 + len(edge0)`` and rows ``y0 .. y1``, in place, inside the
    half-open box ``keep`` (frame px).

    Per column at three sub-columns (frame px): ``anchor3`` the fixed line above the lid, ``edge3`` the
    lid's edge now, ``bot3`` the lower lid at rest and ``low3`` now (moved in a blink); ``edge0`` the
    edge at rest (column centre). ``m`` maps frame pixels to the neutral picture. ``crop`` (the picture
    around the eye), ``bare`` (it with the iris cut out) and ``lid_blur`` share the origin ``(ox, oy)``;
    ``iris`` and ``alpha`` are the iris disc with its corner at ``(ix, iy)`` in the neutral picture,
    already moved by the gaze; ``bot0`` is the lower lid at rest (column centre) and ``below`` how far
    under it the skin starts (frame px); ``lash_along`` the lash line's strength per column.
    """
    h = out.shape[0]
    m00, m01, m02 = m[0, 0], m[0, 1], m[0, 2]
    m10, m11, m12 = m[1, 0], m[1, 1], m[1, 2]
    ih, iw = alpha.shape[0], alpha.shape[1]
    reach = 2.5 * lash_w
    for c in range(edge0.shape[0]):
        x = x0 + c
        if x < keep[0] or x >= keep[2]:
            continue
        a = anchor3[c, 1]
        t = edge3[c, 1]
        t0 = edge0[c]
        lowered = t - t0
        # The lid's skin maps [a, t - band] onto [a, t0 - band] (stretched or pressed), its margin
        # [t - band, t] onto [t0 - band, t0] unstretched.
        skin_now = max(t - band - a, 1e-3)
        skin_was = max(t0 - band - a, 1e-3)
        fade = max(2.5, 0.33 * skin_now)
        ylo = max(int(np.floor(min(a, min(edge3[c, 0], edge3[c, 2])) - 2.5)), y0, 0)
        yhi = min(int(np.ceil(max(bot3[c, 0], max(bot3[c, 1], bot3[c, 2])) + reach + 1.0)), y1 - 1, h - 1)
        b = bot3[c, 1]
        low = low3[c, 1]
        yhi = min(max(yhi, int(np.ceil(b + 2.0 * (b - low))) + 1), y1 - 1, h - 1, keep[3] - 1)
        ylo = max(ylo, keep[1])
        for y in range(ylo, yhi + 1):
            cov_lid = 0.0
            cov_eye = 0.0
            cov_low = 0.0
            for k in range(3):
                cov_lid += _overlap(y, anchor3[c, k], edge3[c, k])
                cov_eye += _overlap(y, edge3[c, k], low3[c, k])
                cov_low += _overlap(y, low3[c, k], bot3[c, k] + 2.0 * (bot3[c, k] - low3[c, k]))
            # The painted lid fades into the warped skin below the anchor, over a third of the lid.
            cov_lid *= (1.0 / 3.0) * min(max((y - a + 0.5) / fade, 0.0), 1.0)
            cov_eye *= 1.0 / 3.0
            cov_low *= 1.0 / 3.0
            s = y - t
            lash_k = 0.0
            if lash_a > 0.0 and -reach < s < reach:
                q = s / lash_w
                lash_k = lash_a * np.exp(-q * q)
            if cov_lid <= 0.0 and cov_eye <= 0.0 and cov_low <= 0.0 and lash_k <= 0.0:
                continue
            px = out[y, x]
            r = float(px[0])
            g = float(px[1])
            bl = float(px[2])
            if cov_lid > 0.0:
                yy = float(y)
                ys = t0 + (yy - t) if yy >= t - band else a + (yy - a) * skin_was / skin_now
                ex = m00 * x + m01 * ys + m02
                ey = m10 * x + m11 * ys + m12
                sr, sg, sb = _sample_at(crop, ox, oy, ex, ey)
                if lowered > 0.0 and yy < t - band:
                    # Skin stretched far streaks; its blurred copy comes in as the stretch grows.
                    w = min((skin_now / skin_was - 1.0) / 0.5, 1.0)
                    br, bg, bb = _sample_at(lid_blur, ox, oy, ex, ey)
                    sr += (br - sr) * w
                    sg += (bg - sg) * w
                    sb += (bb - sb) * w
                    # The lid that unfolds was hidden in the fold, lit like the skin round the eye, not
                    # shadowed like the socket above a deep-set eye: its tone comes in towards its edge.
                    # The lid that unfolds was hidden in the fold. It is lit like the skin under the eye,
                    # not shadowed like the socket above a deep-set eye, so towards its edge it takes that
                    # skin, mirrored about the lids' meeting line (its texture continues the face's).
                    depth = min(max((yy - a) / skin_now, 0.0), 1.0)
                    f = depth * depth * (3.0 - 2.0 * depth) * min(lowered / band, 1.0) * 0.9
                    ym = bot0[c] + below + (t - yy)
                    mx = m00 * x + m01 * ym + m02
                    my = m10 * x + m11 * ym + m12
                    kr, kg, kb = _sample_at(lid_blur, ox, oy, mx, my)
                    # The ball under the lid curves away towards its edge: a little darker there.
                    shade = 1.0 - 0.1 * depth * depth * min(lowered / band, 1.0)
                    sr = (sr + (kr - sr) * f) * shade
                    sg = (sg + (kg - sg) * f) * shade
                    sb = (sb + (kb - sb) * f) * shade
                r += (sr - r) * cov_lid
                g += (sg - g) * cov_lid
                bl += (sb - bl) * cov_lid
            if cov_low > 0.0 and b > low:
                # The lower lid rises a little in a blink: its skin from [b, b + 2 rise] now covers
                # [b - rise, b + 2 rise], its edge first.
                ys = b + (y - low) * (2.0 / 3.0)
                ex = m00 * x + m01 * ys + m02
                ey = m10 * x + m11 * ys + m12
                lr, lg, lb = _sample_at(crop, ox, oy, ex, ey)
                r += (lr - r) * cov_low
                g += (lg - g) * cov_low
                bl += (lb - bl) * cov_low
            if cov_eye > 0.0:
                # The eyeball's white never shows the lid it was under: above the rest edge the top row repeats.
                ys = max(float(y), t0 + 0.5)
                ex = m00 * x + m01 * ys + m02
                ey = m10 * x + m11 * ys + m12
                er, eg, eb = _sample_at(bare, ox, oy, ex, ey)
                ex = m00 * x + m01 * y + m02 - ix
                ey = m10 * x + m11 * y + m12 - iy
                if -1.0 < ex < iw and -1.0 < ey < ih:
                    al = _bilinear1(alpha, ex, ey)
                    if al > 0.0:
                        ir, ig, ib = _sample(iris, min(max(ex, 0.0), iw - 1.0), min(max(ey, 0.0), ih - 1.0))
                        er += (ir - er) * al
                        eg += (ig - eg) * al
                        eb += (ib - eb) * al
                r += (er - r) * cov_eye
                g += (eg - g) * cov_eye
                bl += (eb - bl) * cov_eye
            if lash_k > 0.0:
                k = lash_k * shut * lash_along[c]
                r += (lash[0] - r) * k
                g += (lash[1] - g) * k
                bl += (lash[2] - bl) * k
            px[0] = np.uint8(min(max(r + 0.5, 0.0), 255.0))
            px[1] = np.uint8(min(max(g + 0.5, 0.0), 255.0))
            px[2] = np.uint8(min(max(bl + 0.5, 0.0), 255.0))


@njit(cache=True, nogil=True, inline="always")
def _bilinear1(img, x, y):
    """Bilinear sample of a one-channel float image, zero outside."""
    h = img.shape[0]
    w = img.shape[1]
    fx0 = np.floor(x)
    fy0 = np.floor(y)
    total = 0.0
    for dy in range(2):
        for dx in range(2):
            xi = int(fx0) + dx
            yi = int(fy0) + dy
            if 0 <= xi < w and 0 <= yi < h:
                wx = 1.0 - abs(x - xi)
                wy = 1.0 - abs(y - yi)
                total += wx * wy * img[yi, xi]
    return total


@njit(cache=True, nogil=True)
def _to_frame_run(run, sim, scale):
    """Neutral source points through the eye's similarity to frame pixels, as an x-monotone run."""
    n = run.shape[0]
    xs = np.empty(n)
    ys = np.empty(n)
    for i in range(n):
        xs[i] = (sim[0, 0] * run[i, 0] + sim[0, 1] * run[i, 1] + sim[0, 2] + 0.5) * scale[0] - 0.5
        ys[i] = (sim[1, 0] * run[i, 0] + sim[1, 1] * run[i, 1] + sim[1, 2] + 0.5) * scale[1] - 0.5
    return _monotone(xs, ys)


@njit(cache=True, nogil=True)
def _monotone(xs, ys):
    """``xs, ys`` as ``contours._run`` gives them: x increasing (reversed if need be), then x-monotone."""
    n = xs.shape[0]
    if xs[n - 1] < xs[0]:
        xs = xs[::-1].copy()
        ys = ys[::-1].copy()
    for i in range(1, n):
        xs[i] = max(xs[i], xs[i - 1])
    return xs, ys


@njit(cache=True, nogil=True)
def _geometry(sim, scale, lid_rest, up, lo, top, bot, anchor, sag_src, painted_lid, frame_w):
    """One eye's lines in this frame, per column at three sub-columns (see :mod:`imagetalk.render.eyes`).

    Returns None when the eye is outside the frame, else ``(x0, x1, closure, top3, bot3, edge3, low3,
    anchor3, lash_along)``.
    """
    lx, ly = _to_frame_run(lid_rest, sim, scale)
    ux, uy = _monotone(up[:, 0].copy(), up[:, 1].copy())
    lox, loy = _monotone(lo[:, 0].copy(), lo[:, 1].copy())
    # How far the lid has come down, over the opening at rest; a blink's lid snaps shut near full
    # closure (the expression's lid stops a little short), and rises above its rest place for an
    # upward look.
    rest_at = np.interp(ux, lx, ly)
    opening0 = np.maximum(np.interp(ux, lox, loy) - rest_at, 1e-3)
    closure = min(max((uy - rest_at).sum() / opening0.sum(), -0.5), 1.0)
    snap = min(max((closure - 0.5) / 0.35, 0.0), 1.0)
    closure = closure + (1.0 - closure) * snap * snap * (3.0 - 2.0 * snap)
    tx, ty = _to_frame_run(top, sim, scale)
    bx, by = _to_frame_run(bot, sim, scale)
    ax, ay = _to_frame_run(anchor, sim, scale)
    x0 = max(int(np.floor(min(tx[0], bx[0]))), 0)
    x1 = min(int(np.ceil(max(tx[-1], bx[-1]))) + 1, frame_w)
    if x1 <= x0:
        return None
    n = x1 - x0
    # Shut, the lids meet on an arc from corner to corner a little below the lower lid's middle; where
    # the lower lid lies below the arc (near the corners) it rises to it.
    cx, cy = _to_frame_run(lid_rest[np.array([0, lid_rest.shape[0] - 1])], sim, scale)
    mid = 0.5 * (cx[0] + cx[1])
    half = max(0.5 * (cx[1] - cx[0]), 1e-6)
    sag = sag_src * scale[1]
    shut_by = max(closure, 0.0)
    top3 = np.empty((n, 3))
    bot3 = np.empty((n, 3))
    edge3 = np.empty((n, 3))
    low3 = np.empty((n, 3))
    anchor3 = np.empty((n, 3))
    lash_along = np.empty(n)
    for c in range(n):
        x = float(x0 + c)
        # The lashes thin out towards the corners and stop there.
        lash_along[c] = min(max((1.0 - abs((x - mid) / half)) / 0.2, 0.0), 1.0)
        for k in range(3):
            xk = x + (k - 1) / 3.0
            t = np.interp(xk, tx, ty)
            b = max(np.interp(xk, bx, by), t)
            u = min(max((xk - mid) / half, -1.0), 1.0)
            meet = cy[0] + (cy[1] - cy[0]) * (u + 1.0) / 2.0 + sag * (1.0 - u * u)
            top3[c, k] = t
            bot3[c, k] = b
            low3[c, k] = b + shut_by * (min(meet, b) - b)
            edge = t + closure * (max(meet, t) - t)
            edge3[c, k] = edge
            # A lid that follows the gaze moves a little: the warp's skin above it is right, and painting
            # it anew would draw a seam where the two meet. Only the eyeball below its edge is painted.
            anchor3[c, k] = edge if closure < painted_lid else min(np.interp(xk, ax, ay), min(t, edge) - 1.0)
    return x0, x1, closure, top3, bot3, edge3, low3, anchor3, lash_along


@njit(cache=True, nogil=True)
def _paint_frame(frame, v, vo, upper, lower, rest_up, rest_up_out, gx, gy, scale, top, bot, anchor, sag, width,
                 margin, lash, crop, bare, ox, oy, iris, alpha, ix, iy, axis_x, axis_y, lid_blur, painted_lid, icx, icy,
                 iris_r):
    """:meth:`imagetalk.render.eyes.Eye.paint` in one call: the box written, or ``(-1, -1, -1, -1)``."""
    nothing = (-1, -1, -1, -1)
    moved = False
    for i in range(upper.shape[0]):
        if abs(vo[upper[i], 0] - rest_up_out[i, 0]) > 1e-6 or abs(vo[upper[i], 1] - rest_up_out[i, 1]) > 1e-6:
            moved = True
            break
    if not moved and abs(gx) < 1e-3 and abs(gy) < 1e-3:
        return nothing
    # The eyeball moves with the eye corners only (a blink must not move it): the similarity taking the
    # rest corners to the posed ones.
    last = upper.shape[0] - 1
    a0x, a0y = rest_up[0, 0], rest_up[0, 1]
    vax, vay = rest_up[last, 0] - a0x, rest_up[last, 1] - a0y
    b0x, b0y = v[upper[0], 0], v[upper[0], 1]
    vbx, vby = v[upper[last], 0] - b0x, v[upper[last], 1] - b0y
    na = vax * vax + vay * vay
    cs, sn = 1.0, 0.0
    if na >= 1e-12:
        cs = (vax * vbx + vay * vby) / na
        sn = (vax * vby - vay * vbx) / na
    sim = np.empty((2, 3))
    sim[0, 0], sim[0, 1], sim[0, 2] = cs, -sn, b0x - (cs * a0x - sn * a0y)
    sim[1, 0], sim[1, 1], sim[1, 2] = sn, cs, b0y - (sn * a0x + cs * a0y)
    up = np.empty((upper.shape[0], 2))
    for i in range(upper.shape[0]):
        up[i, 0], up[i, 1] = vo[upper[i], 0], vo[upper[i], 1]
    lo = np.empty((lower.shape[0], 2))
    for i in range(lower.shape[0]):
        lo[i, 0], lo[i, 1] = vo[lower[i], 0], vo[lower[i], 1]
    geometry = _geometry(sim, scale, rest_up, up, lo, top, bot, anchor, sag, painted_lid, frame.shape[1])
    if geometry is None:
        return nothing
    x0, x1, closure, top3, bot3, edge3, low3, anchor3, lash_along = geometry
    lash_w = max(0.8, 0.045 * width)
    y0 = max(int(np.floor(anchor3.min() - 3.0)), 0)
    y1 = min(int(np.ceil(bot3.max() + 3.0 * lash_w)) + 2, frame.shape[0])
    if y1 <= y0:
        return nothing
    # Frame pixel -> posed source pixel (undo the output scale) -> neutral source pixel (inverse similarity).
    det = cs * cs + sn * sn
    i00, i01, i10, i11 = cs / det, sn / det, -sn / det, cs / det
    t0 = -(i00 * sim[0, 2] + i01 * sim[1, 2])
    t1 = -(i10 * sim[0, 2] + i11 * sim[1, 2])
    px, py = 1.0 / scale[0], 1.0 / scale[1]
    qx, qy = 0.5 / scale[0] - 0.5, 0.5 / scale[1] - 0.5
    m = np.empty((2, 3))
    m[0, 0], m[0, 1], m[0, 2] = i00 * px, i01 * py, i00 * qx + i01 * qy + t0
    m[1, 0], m[1, 1], m[1, 2] = i10 * px, i11 * py, i10 * qx + i11 * qy + t1
    band = max(1.0, margin)
    move_x = gx * axis_x - gy * axis_y
    move_y = gx * axis_y + gy * axis_x
    shut = min(max(closure / 0.5, 0.0), 1.0)
    keep = (x0, y0, x1, y1)
    if closure < painted_lid and iris_r > 0.0:
        # With the lid left to the warp only the iris changes the eyeball: its hole and where it went.
        reach = (1.08 * iris_r + 3.5) * np.sqrt(det) * max(scale[0], scale[1]) + 1.0
        fx0 = (sim[0, 0] * icx + sim[0, 1] * icy + sim[0, 2] + 0.5) * scale[0] - 0.5
        fy0 = (sim[1, 0] * icx + sim[1, 1] * icy + sim[1, 2] + 0.5) * scale[1] - 0.5
        mx, my = icx + move_x, icy + move_y
        fx1 = (sim[0, 0] * mx + sim[0, 1] * my + sim[0, 2] + 0.5) * scale[0] - 0.5
        fy1 = (sim[1, 0] * mx + sim[1, 1] * my + sim[1, 2] + 0.5) * scale[1] - 0.5
        keep = (max(x0, int(np.floor(min(fx0, fx1) - reach))), max(y0, int(np.floor(min(fy0, fy1) - reach))),
                min(x1, int(np.ceil(max(fx0, fx1) + reach)) + 1), min(y1, int(np.ceil(max(fy0, fy1) + reach)) + 1))
        if keep[2] <= keep[0] or keep[3] <= keep[1]:
            return nothing
    _paint(frame, x0, y0, y1, anchor3, edge3, bot3, low3, top3[:, 1].copy(), m, band, lash_w, lash, 0.8, shut,
           crop, bare, ox, oy, iris, alpha, ix + move_x, iy + move_y, lid_blur, bot3[:, 1].copy(), 0.06 * width,
           lash_along, keep)
    return keep
