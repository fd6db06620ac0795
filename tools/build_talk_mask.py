"""Regenerate the generic Talk Mask and its expression pool (package data).

    python tools/build_talk_mask.py

Writes ``src/imagetalk/data/talk_mask.json`` and ``expressions.json``. Never
edit those files by hand: change this script and run it again.

How the mask is made:

1. Landmarks are found on a reference face, ``skimage.data.astronaut()``
   (public domain, NASA), and made left-right symmetric by averaging each
   landmark with its mirror partner. The mouth is closed and the eyes are
   kept as they are: the generic mask is a neutral face.
2. A subset of the 468 landmarks becomes the control vertices: lip contours
   (outer and inner), eyelids, brows, nose, cheeks, chin and jaw, and the
   forehead below the hair. A ring of guard vertices around the head is
   added; it never moves, so everything beyond it stays exactly as in the
   image.
3. The triangles come from a constrained Delaunay triangulation (the
   ``triangle`` package, dev-time only) made on a copy with the mouth and eyes
   opened, so that no triangle bridges the lips or the lids. The topology is
   then fixed forever.
4. Expressions are offsets from the neutral mask in mask coordinates,
   generated from a few articulatory parameters per mouth shape (jaw drop,
   upper-lip raise, lip width, rounding, pressing), the way the paper's
   authors shaped key frames by moving vertices while watching a mirror.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "src" / "imagetalk" / "data"

# --- which landmarks become control vertices, by group (mediapipe's indices) --------------------
# Mediapipe's "right" is the subject's right, which is the image's left.
GROUPS: dict[str, list[int]] = {
    "outer_lip_upper": [61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291],
    "outer_lip_lower": [61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291],
    "inner_lip_upper": [78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308],
    "inner_lip_lower": [78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308],
    "right_eye_upper": [33, 246, 161, 159, 157, 173, 133],
    "right_eye_lower": [33, 7, 144, 145, 153, 155, 133],
    "left_eye_upper": [263, 466, 388, 386, 384, 398, 362],
    "left_eye_lower": [263, 249, 373, 374, 380, 382, 362],
    "right_brow": [70, 63, 105, 66, 107, 55, 65, 52, 46],
    "left_brow": [300, 293, 334, 296, 336, 285, 295, 282, 276],
    "nose": [168, 6, 197, 195, 4, 1, 2, 98, 327, 64, 294, 129, 358],
    "cheeks": [116, 345, 50, 280, 205, 425, 92, 322, 36, 266],
    "chin": [18, 200, 57, 287, 212, 432, 32, 262],
    "forehead": [151, 108, 337, 69, 299],
    "face_oval": [10, 338, 297, 332, 284, 251, 389, 356, 454, 323, 361, 288, 397, 365, 379, 378, 400, 377,
                  152, 148, 176, 149, 150, 136, 172, 58, 132, 93, 234, 127, 162, 21, 54, 103, 67, 109],
}
GUARD_COUNT = 20
GUARD_SCALE = (1.9, 1.7)  # the ring's size relative to the face oval, x and y

# --- mouth shapes: articulatory parameters -----------------------------------------------------
# jaw: chin and lower lip drop (face heights); raise: upper lip lift (face heights);
# width: lip width change (fraction); round: rounding (0..1); press: lips pressed (0..1);
# tuck: lower lip lifted toward the upper teeth (face heights), for f.
SHAPE_PARAMETERS: dict[str, dict[str, float]] = {
    "rest": {},
    "closed": {"press": 1.0},
    "lip_teeth": {"jaw": 0.012, "raise": 0.014, "tuck": 0.012},
    "teeth": {"jaw": 0.022, "raise": 0.005, "width": 0.04},
    "teeth_forward": {"jaw": 0.022, "raise": 0.007, "width": -0.12, "round": 0.25},
    "open": {"jaw": 0.10, "raise": 0.012, "width": 0.02},
    "mid": {"jaw": 0.052, "raise": 0.008, "width": 0.05},
    "spread": {"jaw": 0.026, "raise": 0.007, "width": 0.15},
    "round": {"jaw": 0.055, "raise": 0.008, "width": -0.22, "round": 0.6},
    "round_close": {"jaw": 0.032, "raise": 0.004, "width": -0.30, "round": 1.0},
}


def reference_landmarks() -> np.ndarray:
    """Symmetric landmarks of the reference face, in pixels."""
    from skimage import data

    from imagetalk.face.landmarks import find_faces

    faces = find_faces(data.astronaut())
    if not faces:
        raise SystemExit("no face found on the reference image")
    points = faces[0].points_px.astype(np.float64)
    # Roll the face upright about its centre, then mirror about its midline.
    right_eye, left_eye = points[[33, 133]].mean(0), points[[263, 362]].mean(0)
    angle = math.atan2(left_eye[1] - right_eye[1], left_eye[0] - right_eye[0])
    rot = np.array([[math.cos(-angle), -math.sin(-angle)], [math.sin(-angle), math.cos(-angle)]])
    centre = points.mean(0)
    points = (points - centre) @ rot.T
    midline = points[[168, 6, 1, 0, 17, 152, 10]][:, 0].mean()
    mirrored = points.copy()
    mirrored[:, 0] = 2 * midline - mirrored[:, 0]
    partner = np.array([int(np.argmin(((points - m) ** 2).sum(1))) for m in mirrored])
    symmetric = (points + mirrored[partner]) / 2
    return symmetric


def close_mouth(points: np.ndarray) -> None:
    """Put each upper inner lip landmark and its lower partner at their common middle."""
    upper, lower = GROUPS["inner_lip_upper"], GROUPS["inner_lip_lower"]
    for u, d in zip(upper[1:-1], lower[1:-1], strict=True):
        points[u] = points[d] = (points[u] + points[d]) / 2


def guard_ring(face: np.ndarray) -> np.ndarray:
    """An ellipse around the face oval, a little lower so the neck is inside it."""
    centre = face.mean(0) + np.array([0.0, 0.08 * np.ptp(face[:, 1])])
    radius = np.ptp(face, axis=0) / 2 * GUARD_SCALE
    angles = np.linspace(0, 2 * math.pi, GUARD_COUNT, endpoint=False) - math.pi / 2
    return centre + np.stack([np.cos(angles), np.sin(angles)], 1) * radius


def build() -> None:
    import triangle  # dev-time dependency: pip install triangle

    points = reference_landmarks()
    close_mouth(points)
    order: list[int] = []
    for ids in GROUPS.values():
        order.extend(i for i in ids if i not in order)
    face = points[order]
    guard = guard_ring(face)
    vertices = np.concatenate([face, guard])
    landmark_ids = order + [-1] * GUARD_COUNT
    roles = ["face"] * len(order) + ["guard"] * GUARD_COUNT

    # Normalize: the face vertices' bounding box becomes [0, 1] x [0, 1].
    low, size = face.min(0), np.ptp(face, axis=0)
    vertices = (vertices - low) / size
    index = {lm: i for i, lm in enumerate(order)}
    groups = {name: [index[i] for i in ids] for name, ids in GROUPS.items()}
    groups["guard"] = list(range(len(order), len(vertices)))

    # Triangulate with the mouth and eyes held open, so no triangle crosses a lip or lid.
    opened = vertices.copy()
    for name, direction in (("inner_lip_upper", -1), ("inner_lip_lower", 1)):
        opened[groups[name][1:-1], 1] += direction * 0.02
    for side in ("right", "left"):
        opened[groups[f"{side}_eye_upper"][1:-1], 1] -= 0.01
        opened[groups[f"{side}_eye_lower"][1:-1], 1] += 0.01
    segments = []

    def chain(ids: list[int], closed: bool = False) -> None:
        pairs = list(zip(ids[:-1], ids[1:], strict=True))
        if closed:
            pairs.append((ids[-1], ids[0]))
        segments.extend(pairs)

    for name in ("outer_lip_upper", "outer_lip_lower", "inner_lip_upper", "inner_lip_lower",
                 "right_eye_upper", "right_eye_lower", "left_eye_upper", "left_eye_lower"):
        chain(groups[name])
    chain(groups["face_oval"], closed=True)
    chain(groups["guard"], closed=True)
    result = triangle.triangulate({"vertices": opened, "segments": np.array(segments)}, "p")
    if len(result["vertices"]) != len(vertices):
        raise SystemExit("the triangulation added vertices; adjust the groups")
    triangles = result["triangles"].astype(int)
    # Counter-clockwise on screen (y down): the cross product must be negative.
    a, b, c = (opened[triangles[:, i]] for i in range(3))
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    flip = cross > 0
    triangles[flip] = triangles[flip][:, [0, 2, 1]]

    mouth = set(groups["inner_lip_upper"] + groups["inner_lip_lower"])
    eyes = [set(groups[f"{side}_eye_upper"] + groups[f"{side}_eye_lower"]) for side in ("right", "left")]
    triangle_groups = {
        "mouth_interior": [t for t, tri in enumerate(triangles.tolist()) if set(tri) <= mouth],
        "eye_interior": [t for t, tri in enumerate(triangles.tolist()) if any(set(tri) <= e for e in eyes)],
    }
    mask = {
        "format": "imagetalk.talk_mask",
        "version": 1,
        "provenance": "generated by tools/build_talk_mask.py from mediapipe face landmarks of "
                      "skimage.data.astronaut() (public domain, NASA), symmetrized",
        "vertices": np.round(vertices, 6).tolist(),
        "landmark_ids": landmark_ids,
        "roles": roles,
        "triangles": triangles.tolist(),
        "groups": groups,
        "triangle_groups": triangle_groups,
    }
    expressions = {name: shape_offsets(vertices, groups, **params).round(6).tolist()
                   for name, params in SHAPE_PARAMETERS.items()}
    expressions["blink"] = blink_offsets(vertices, groups).round(6).tolist()
    pool = {
        "format": "imagetalk.expressions",
        "version": 1,
        "provenance": "generated by tools/build_talk_mask.py: offsets from the neutral Talk Mask in mask "
                      "coordinates, from articulatory parameters per mouth shape",
        "vertex_count": len(vertices),
        "parameters": SHAPE_PARAMETERS,
        "expressions": expressions,
    }
    (DATA / "talk_mask.json").write_text(json.dumps(mask, indent=None) + "\n", encoding="utf-8")
    (DATA / "expressions.json").write_text(json.dumps(pool, indent=None) + "\n", encoding="utf-8")
    print(f"Talk Mask: {len(vertices)} vertices ({len(order)} on the face), {len(triangles)} triangles")


def shape_offsets(vertices: np.ndarray, groups: dict[str, list[int]], jaw: float = 0.0, raise_: float = 0.0,
                  width: float = 0.0, round: float = 0.0, press: float = 0.0, tuck: float = 0.0,
                  **aliases: float) -> np.ndarray:
    """Offsets of every vertex for one mouth shape, in mask coordinates.

    The lips move by rule; the skin around them follows smoothly (a Gaussian
    falloff from the nearest lip vertices), and the jaw line turns about the ears.
    """
    raise_ = aliases.get("raise", raise_)
    offsets = np.zeros_like(vertices)
    corners = [groups["outer_lip_upper"][0], groups["outer_lip_upper"][-1]]
    inner_corners = [groups["inner_lip_upper"][0], groups["inner_lip_upper"][-1]]
    centre = vertices[inner_corners].mean(0)
    half_width = abs(vertices[corners[1], 0] - vertices[corners[0], 0]) / 2
    inner_half_width = abs(vertices[inner_corners[1], 0] - vertices[inner_corners[0], 0]) / 2
    outer = set(groups["outer_lip_upper"] + groups["outer_lip_lower"])
    upper = set(groups["outer_lip_upper"][1:-1] + groups["inner_lip_upper"][1:-1])
    lower = set(groups["outer_lip_lower"][1:-1] + groups["inner_lip_lower"][1:-1])
    lip_ids = sorted(upper | lower | set(corners) | set(inner_corners))
    # Rounding pushes the lips forward: narrower, with a taller opening.
    x_scale = width - 0.25 * round
    opening = 0.22 * inner_half_width * round

    for i in lip_ids:
        u = float(np.clip((vertices[i, 0] - centre[0]) / half_width, -1, 1))
        bulge = 1 - u * u  # 1 in the middle of the lips, 0 at the corners
        thin = 0.85 if i in outer else 1.0
        dx = x_scale * (vertices[i, 0] - centre[0])
        if i in lower:
            dy = jaw * (0.4 + 0.6 * bulge) * (0.96 if i in outer else 1.0) - tuck * bulge
            dy += opening * bulge * thin - (press * 0.006 * bulge if i in outer else 0.0)
        elif i in upper:
            dy = -raise_ * bulge * thin - opening * bulge * thin + (press * 0.006 * bulge if i in outer else 0.0)
            dy += 0.4 * jaw * u**4  # near the corners the upper lip is pulled down with them
        else:  # a corner follows the jaw part way
            dy = 0.4 * jaw
        offsets[i] = (dx, dy)

    # The jaw turns about the ears: the chin follows fully, the jaw line less toward the ears.
    chin_y = vertices[groups["face_oval"][18], 1]  # landmark 152, the chin's lowest point
    ear_y = vertices[[groups["face_oval"][8], groups["face_oval"][28]], 1].mean()  # landmarks 454, 234
    for i in groups["face_oval"]:
        offsets[i, 1] += jaw * float(np.clip((vertices[i, 1] - ear_y) / (chin_y - ear_y),
                                             0, 1)) ** 1.5
    # Skin near the mouth follows the lips, fading with distance; below the mouth it also rides the jaw.
    lips = vertices[lip_ids]
    for i in groups["chin"] + groups["cheeks"] + groups["nose"]:
        distance = np.hypot(*(lips - vertices[i]).T)
        weights = np.exp(-((distance / 0.06) ** 2))
        near = float(np.exp(-((distance.min() / 0.11) ** 2)))
        offsets[i] += near * (weights[:, None] * offsets[lip_ids]).sum(0) / weights.sum()
        below = float(np.clip((vertices[i, 1] - centre[1]) / (chin_y - centre[1]), 0, 1))
        offsets[i, 1] += jaw * below * (1 - near)
    return offsets


def blink_offsets(vertices: np.ndarray, groups: dict[str, list[int]]) -> np.ndarray:
    """Upper lids pulled down onto the lower lids (paper §5.4), brows following a little."""
    offsets = np.zeros_like(vertices)
    for side in ("right", "left"):
        upper, lower = groups[f"{side}_eye_upper"], groups[f"{side}_eye_lower"]
        lower_sorted = sorted(lower, key=lambda i: vertices[i, 0])
        xs, ys = vertices[lower_sorted, 0], vertices[lower_sorted, 1]
        gap = 0.0
        for i in upper[1:-1]:
            target = float(np.interp(vertices[i, 0], xs, ys))
            offsets[i, 1] = 0.92 * (target - vertices[i, 1])
            gap = max(gap, target - vertices[i, 1])
        upper_sorted = sorted(upper, key=lambda i: vertices[i, 0])
        for i in lower[1:-1]:
            local_gap = vertices[i, 1] - float(np.interp(vertices[i, 0], vertices[upper_sorted, 0],
                                                          vertices[upper_sorted, 1]))
            offsets[i, 1] = -0.06 * max(local_gap, 0.0)
        for i in groups[f"{side}_brow"]:
            offsets[i, 1] = 0.12 * gap
    return offsets


if __name__ == "__main__":
    build()
