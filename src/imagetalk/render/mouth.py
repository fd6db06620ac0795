"""Paint the inside of an open mouth over a warped frame.

Warping the neutral image stretches closed lips but cannot invent what is
behind them, so once the lips part the gap is painted: a dark cavity, shaded
darker toward its centre (the back of the mouth), with a hint of upper teeth
just under the upper lip. Colours come from the lips themselves
(:func:`sample_mouth_colours`), so the result fits photos, paintings and
cartoons alike.

All work happens inside the polygon's bounding box, in float32, so painting
costs a fraction of a millisecond. Colours are in the frame's channel order;
the project's frames are RGB, which is what "warm" teeth assume.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["fill_mouth", "sample_mouth_colours", "keep_source_interior"]

#: Sub-pixel bits for cv2.fillPoly: vertex positions keep 1/16 px precision.
_SHIFT = 4
#: A warm off-white (RGB) for teeth in a well-lit face; scaled by brightness.
_TEETH_RGB = np.array([238.0, 230.0, 212.0], np.float32)


def _area(poly: np.ndarray) -> float:
    """Unsigned shoelace area of a closed polygon, in px²."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _bbox(poly: np.ndarray, shape: tuple[int, ...], margin: int) -> tuple[int, int, int, int] | None:
    """Half-open integer box around ``poly`` plus ``margin``, clipped to the frame."""
    h, w = shape[:2]
    x0 = max(int(np.floor(poly[:, 0].min())) - margin, 0)
    y0 = max(int(np.floor(poly[:, 1].min())) - margin, 0)
    x1 = min(int(np.ceil(poly[:, 0].max())) + margin + 1, w)
    y1 = min(int(np.ceil(poly[:, 1].max())) + margin + 1, h)
    if x0 >= x1 or y0 >= y1:
        return None
    return x0, y0, x1, y1


def _coverage(poly: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """Antialiased polygon coverage in [0, 1] over ``box`` (float32, box-shaped).

    ``fillPoly`` with ``LINE_AA`` and sub-pixel shift gives a soft 1 px edge
    without supersampling the whole box.
    """
    x0, y0, x1, y1 = box
    m = np.zeros((y1 - y0, x1 - x0), np.uint8)
    pts = np.round((poly - (x0, y0)) * (1 << _SHIFT)).astype(np.int32)
    cv2.fillPoly(m, [pts], 255, lineType=cv2.LINE_AA, shift=_SHIFT)
    return m.astype(np.float32) * (1.0 / 255.0)


def _upper_lower(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split the inner lip contour into upper (left→right) and lower (left→right) runs.

    The contour runs along the upper lip from the left corner to the right
    corner, then back along the lower lip. The right corner is the point with
    the largest x; both runs include both corners.
    """
    right = int(np.argmax(poly[:, 0]))
    upper = poly[: right + 1]
    lower = np.concatenate([poly[right:], poly[:1]])[::-1]
    return upper, lower


def _interp_y(run: np.ndarray, xs: np.ndarray) -> np.ndarray:
    """y of a lip run at columns ``xs`` (clamped at the corners)."""
    order = np.argsort(run[:, 0], kind="stable")
    return np.interp(xs, run[order, 0], run[order, 1])


def fill_mouth(
    frame: np.ndarray,
    inner_lip_px: np.ndarray,
    colour_dark: tuple[int, int, int],
    opening: float,
    colour_teeth: tuple[int, int, int] | None = None,
) -> None:
    """Paint the oral cavity inside the inner lip contour, in place.

    Parameters
    ----------
    frame : (H, W, 3) uint8 array
        The warped frame; modified inside the polygon's bounding box only.
    inner_lip_px : (N, 2) float array
        Inner lip contour, closed implicitly: upper inner lip left→right, then
        lower inner lip right→left, in frame pixels.
    colour_dark : (int, int, int)
        Colour of the cavity where it is lightest (near the lips).
    opening : float
        How open the mouth is, in [0, 1]; scales how much upper teeth show.
    colour_teeth : (int, int, int), optional
        Teeth colour, e.g. from :func:`sample_mouth_colours`. By default a warm
        off-white scaled by the brightness of the lips around the polygon.

    Notes
    -----
    Does nothing when the polygon's area is below 2 px² (closed mouth).
    """
    poly = np.asarray(inner_lip_px, dtype=np.float64).reshape(-1, 2)
    if len(poly) < 3 or not np.isfinite(poly).all() or _area(poly) < 2.0:
        return
    box = _bbox(poly, frame.shape, margin=2)
    if box is None:
        return
    x0, y0, x1, y1 = box
    alpha = _coverage(poly, box)
    if not alpha.any():
        return
    region = frame[y0:y1, x0:x1]
    bh, bw = alpha.shape
    opening = float(np.clip(opening, 0.0, 1.0))

    # Per-column lip lines, so shading and teeth follow the mouth's shape
    # even when it is tilted or lopsided.
    xs = np.arange(x0, x1, dtype=np.float64)
    upper, lower = _upper_lower(poly)
    y_up = _interp_y(upper, xs)
    y_lo = _interp_y(lower, xs)
    height = np.maximum(y_lo - y_up, 1e-3)
    ys = np.arange(y0, y1, dtype=np.float64)[:, None]
    # t: 0 at the upper lip, 1 at the lower lip, per column.
    t = np.clip((ys - y_up[None, :]) / height[None, :], 0.0, 1.0)

    # Horizontal position: -1 at the left corner, +1 at the right corner.
    left, right = poly[:, 0].min(), poly[:, 0].max()
    half_w = max((right - left) * 0.5, 1e-3)
    u = np.clip((xs - (left + right) * 0.5) / half_w, -1.0, 1.0)

    # Cavity: the back of the mouth gets less light than near the lips, so
    # darken toward the vertical and horizontal centre (down to ~45 %).
    depth = (1.0 - (2.0 * t - 1.0) ** 2) * (1.0 - 0.6 * u[None, :] ** 2)
    shade = (1.0 - 0.55 * depth).astype(np.float32)
    colour = np.asarray(colour_dark, np.float32)[None, None, :] * shade[:, :, None]

    if opening > 0.0:
        if colour_teeth is None:
            ring = alpha < 0.02
            lum = float(region[ring].mean()) if ring.any() else 128.0
            teeth = _TEETH_RGB * float(np.clip(0.45 + lum / 255.0 * 0.7, 0.45, 1.0))
        else:
            teeth = np.asarray(colour_teeth, np.float32)
        # Visible incisor height grows with the opening but never fills the gap;
        # the teeth recede (and darken) toward the mouth corners.
        band = np.minimum(0.11 * (right - left) * opening, 0.45 * height)
        band = band * np.sqrt(np.clip(1.0 - u**2, 0.0, 1.0))
        dist = ys - y_up[None, :]
        # Soft lower edge (about 1 px) so the teeth do not look cut out.
        teeth_a = np.clip(band[None, :] - dist + 0.5, 0.0, 1.0)
        teeth_a *= np.clip(opening * 2.5, 0.0, 1.0)
        # Slight vertical gradient: lit at the lip, shadowed toward the tip.
        lit = 1.0 - 0.18 * np.clip(dist / np.maximum(band[None, :], 1e-3), 0.0, 1.0)
        lit *= 1.0 - 0.35 * u[None, :] ** 2
        teeth_px = teeth[None, None, :] * lit[:, :, None].astype(np.float32)
        ta = teeth_a[:, :, None].astype(np.float32)
        colour = colour * (1.0 - ta) + teeth_px * ta

    a = alpha[:, :, None]
    blended = region.astype(np.float32) * (1.0 - a) + colour * a
    region[...] = np.clip(blended + 0.5, 0, 255).astype(np.uint8)


def sample_mouth_colours(
    image: np.ndarray, outer_lip_px: np.ndarray
) -> tuple[tuple[int, int, int], tuple[int, int, int]]:
    """Derive cavity and teeth colours from the lips of ``image``.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        The neutral image (RGB).
    outer_lip_px : (N, 2) float array
        Outer lip contour, in order, in image pixels.

    Returns
    -------
    dark_rgb : (int, int, int)
        The lip colour darkened and slightly desaturated: a cavity that reads
        as "inside this mouth" for any art style.
    teeth_rgb : (int, int, int)
        A warm off-white scaled by the brightness of the face around the lips.
    """
    poly = np.asarray(outer_lip_px, dtype=np.float64).reshape(-1, 2)
    fallback_lip = np.array([150.0, 80.0, 80.0], np.float32)
    lip = fallback_lip
    skin_lum = 160.0
    box = _bbox(poly, image.shape, margin=max(2, int(0.25 * np.ptp(poly[:, 0])))) if len(poly) >= 3 else None
    if box is not None:
        x0, y0, x1, y1 = box
        region = image[y0:y1, x0:x1].astype(np.float32)
        alpha = _coverage(poly, box)
        inside = alpha > 0.5
        if inside.any():
            lip = region[inside].mean(axis=0)
        outside = alpha < 0.01
        if outside.any():
            skin_lum = float(region[outside].mean())
    # Dark cavity: about a quarter of the lip colour, pulled a little toward
    # its own grey so saturated cartoon lips do not give a neon mouth.
    grey = float(lip.mean())
    dark = (0.8 * lip + 0.2 * grey) * 0.28
    dark = np.clip(dark, 8.0, 90.0)
    teeth = _TEETH_RGB * float(np.clip(0.45 + skin_lum / 255.0 * 0.7, 0.45, 1.0))
    return _rgb(dark), _rgb(teeth)


def _rgb(v: np.ndarray) -> tuple[int, int, int]:
    """Round a 3-vector to an integer colour tuple."""
    return int(round(float(v[0]))), int(round(float(v[1]))), int(round(float(v[2])))


def keep_source_interior(
    frame: np.ndarray,
    source: np.ndarray,
    source_inner_px: np.ndarray,
    frame_inner_px: np.ndarray,
    shift_px: np.ndarray,
    scale_xy: np.ndarray,
) -> None:
    """Show a mouth that is already open in the source (teeth, tongue) inside the new opening, in place.

    A photo of a smile already shows teeth. Painting a cavity over them would
    lose them, and stretching them with the warp makes them long. Instead the
    source's own interior is carried along with the upper lip, the way upper
    teeth ride on the upper jaw, and clipped to the new opening; the cavity
    painted before shows wherever the moved interior does not reach.

    Parameters
    ----------
    frame : (h, w, 3) uint8 array
        The frame with the cavity already painted; modified in the new opening's box only.
    source : (H, W, 3) uint8 array
        The neutral image.
    source_inner_px : (N, 2) float array
        The inner lip contour of the neutral face, in source pixels.
    frame_inner_px : (N, 2) float array
        The inner lip contour now, in frame pixels.
    shift_px : (2,) float array
        How far the upper lip has moved, in source pixels.
    scale_xy : (2,) float array
        Frame pixels per source pixel.
    """
    box = _bbox(frame_inner_px, frame.shape, 2)
    if box is None or _area(source_inner_px) < 2.0:
        return
    x0, y0, x1, y1 = box
    opening = _coverage(frame_inner_px, box)
    # Where each frame pixel of the box comes from in the source, pixel centres aligned.
    xs = (np.arange(x0, x1, dtype=np.float32) + 0.5) / np.float32(scale_xy[0]) - 0.5 - np.float32(shift_px[0])
    ys = (np.arange(y0, y1, dtype=np.float32) + 0.5) / np.float32(scale_xy[1]) - 0.5 - np.float32(shift_px[1])
    map_x, map_y = np.meshgrid(xs, ys)
    pixels = cv2.remap(source, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    source_box = _bbox(source_inner_px, source.shape, 2)
    if source_box is None:
        return
    inside = np.zeros(source.shape[:2], np.float32)
    sx0, sy0, sx1, sy1 = source_box
    inside[sy0:sy1, sx0:sx1] = _coverage(source_inner_px, source_box)
    carried = cv2.remap(inside, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    alpha = (opening * carried)[:, :, None]
    region = frame[y0:y1, x0:x1].astype(np.float32)
    frame[y0:y1, x0:x1] = (region * (1 - alpha) + pixels.astype(np.float32) * alpha + 0.5).astype(np.uint8)
