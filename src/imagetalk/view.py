"""The face's view: one face posed at any time of any timeline, and drawn at one size.

A :class:`FaceView` is built once per face, output size and expression pool. Front ends own their
clock and their timelines and ask the view for ``pose(timeline, t)`` and ``render(vertices)``;
swapping timelines rebuilds nothing. This is where the animate stage (what moves, when) meets the
face stage (where the mask lies on the picture) and the render stage (the pixels).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from imagetalk.animate.emotion import emotion_weights
from imagetalk.animate.life import blink_weight, head_at, head_depth, move_head, perturb
from imagetalk.animate.pose import blend_offsets, mouth_weights
from imagetalk.animate.visemes import SHAPES
from imagetalk.face.mask import expression_to_image, load_expressions, load_talk_mask
from imagetalk.types import ExpressionPool, Face, FaceLandmarks, Timeline

if TYPE_CHECKING:
    from imagetalk.render.face import FaceRenderer

__all__ = ["FaceView", "Poser", "pose_at", "output_size", "draw_mask_overlay", "save_faces_preview"]

_MAX_DEFAULT_SIDE = 1920
#: Mouth shapes that close the lips: emotions may not part the lips while these are shown.
_LIP_CLOSING = frozenset({"closed", "lip_teeth"})
_MOUTH_SHAPES = frozenset(SHAPES)


@dataclass(frozen=True, eq=False)
class Poser:
    """What a pose needs to know about a face, computed once (part of a :class:`FaceView`)."""

    face: Face
    pool: ExpressionPool
    lip_pairs: np.ndarray
    moving: np.ndarray
    centre_px: np.ndarray
    radius_px: float
    closure_px: np.ndarray
    depth: np.ndarray

    @classmethod
    def for_face(cls, face: Face, pool: ExpressionPool | None = None) -> Poser:
        generic = load_talk_mask()
        pool = pool or load_expressions()
        upper, lower = generic.groups["inner_lip_upper"], generic.groups["inner_lip_lower"]
        moving = generic.roles == "face"
        oval = face.mask.vertices_px[list(generic.groups["face_oval"])]
        centre, radius = oval.mean(axis=0), float(np.ptp(oval[:, 0])) / 2 or 1.0
        return cls(face, pool, np.array(list(zip(upper, lower, strict=True))), moving, centre, radius,
                   _closure(face.mask.vertices_px, generic.groups),
                   head_depth(face.mask.vertices_px[moving], centre, radius))


def _closure(vertices: np.ndarray, groups: dict[str, tuple[int, ...]]) -> np.ndarray:
    """Offsets (pixels) that close a mouth the source shows open, such as a smile with teeth.

    The mouth shapes are offsets from a closed mouth. On a face whose picture
    has parted lips, each shape is applied on top of this closure, so the lips
    still meet for b p m; at rest the picture is shown as it is.
    """
    closure = np.zeros_like(vertices)
    for name, outer in (("inner_lip_upper", "outer_lip_upper"), ("inner_lip_lower", "outer_lip_lower")):
        partner = "inner_lip_lower" if name == "inner_lip_upper" else "inner_lip_upper"
        for index, (own, other) in enumerate(zip(groups[name], groups[partner], strict=True)):
            closure[own] = (vertices[other] - vertices[own]) / 2
            # The outer lip follows most of the way, so the lip keeps most of its thickness.
            closure[groups[outer][index]] = 0.7 * closure[own]
    return closure


def pose_at(poser: Poser, timeline: Timeline, time_s: float) -> np.ndarray:
    """Every mask vertex, in image pixels, at ``time_s``: a pure function of the timeline.

    The mouth key frames, the blink and the emotions blend as expression
    offsets (paper §2.1-§2.2); head motion and perturbation then move the
    face inside its fixed guard ring (§5.3, §5.5).
    """
    weights = mouth_weights(timeline, time_s)
    blink = blink_weight(timeline.blinks_s, time_s)
    if blink > 0:
        weights["blink"] = blink
    held = emotion_weights(timeline.emotions, time_s)
    weights.update(held)
    offsets = blend_offsets(poser.pool, weights, poser.lip_pairs, _LIP_CLOSING, frozenset(held))
    vertices = expression_to_image(poser.face.mask, offsets)
    speaking = sum(w for name, w in weights.items() if name in _MOUTH_SHAPES and name != "rest")
    if speaking:
        vertices = vertices + min(speaking, 1.0) * poser.closure_px
    vertices = move_head(vertices, poser.moving, poser.centre_px, poser.radius_px, head_at(timeline.head, time_s),
                         poser.depth)
    vertices = perturb(vertices, poser.moving, poser.centre_px, poser.radius_px, time_s, timeline.jitter_px,
                       timeline.seed)
    # A face that touches the picture's edge (a chin on the bottom row) must not be pulled past it: what lies
    # beyond the edge is unknown, and sampling it smears the edge row into streaks.
    width, height = poser.face.mask.image_size_px
    vertices[poser.moving] = np.clip(vertices[poser.moving], 0.0, [width - 1.0, height - 1.0])
    return vertices


def output_size(face: Face, size: int | None = None) -> tuple[int, int]:
    """``(width, height)`` of the frames: the long side ``size`` (the image's own, at most 1920, if ``None``), even."""
    height, width = face.image.shape[:2]
    long_side = max(width, height)
    target = size or min(long_side, _MAX_DEFAULT_SIDE)
    scale = target / long_side if target != long_side else 1.0
    return max(2, round(width * scale / 2) * 2), max(2, round(height * scale / 2) * 2)


@dataclass(frozen=True, eq=False)
class FaceView:
    """One face, ready to be posed and drawn at one size: built once, used for any timeline.

    A front end owns its clock and its timelines; it asks the view for the pose at a time and draws
    it. Swapping timelines (a new utterance, an idle face) rebuilds nothing.

    Attributes
    ----------
    face : Face
    poser : Poser
        The face's expressions and what posing needs, computed once.
    size_px : (int, int)
        ``(width, height)`` of the frames.

    Examples
    --------
    >>> view = FaceView.of(face, size=512)  # doctest: +SKIP
    >>> frame = view.render(view.pose(timeline, 1.25))  # doctest: +SKIP
    """

    face: Face
    poser: Poser
    size_px: tuple[int, int]

    @classmethod
    def of(cls, face: Face, size: int | None = None, pool: ExpressionPool | None = None) -> FaceView:
        """The view of ``face``: frames of long side ``size``, the expressions ``pool`` (packaged if ``None``)."""
        return cls(face, Poser.for_face(face, pool), output_size(face, size))

    @functools.cached_property
    def renderer(self) -> FaceRenderer:
        """The face's renderer, made on first use: a view that is only posed (the web page) never makes one."""
        # The renderer's kernels need numba (0.4 s and 160 MB to import): only drawing loads it.
        from imagetalk.render.face import FaceRenderer

        groups = load_talk_mask().groups
        mask = self.face.mask
        return FaceRenderer(
            self.face.image, mask.vertices_px, mask.triangles,
            inner_lip_upper=groups["inner_lip_upper"], inner_lip_lower=groups["inner_lip_lower"],
            outer_lip_upper=groups["outer_lip_upper"], outer_lip_lower=groups["outer_lip_lower"],
            eyes=[(groups["right_eye_upper"], groups["right_eye_lower"]),
                  (groups["left_eye_upper"], groups["left_eye_lower"])],
            output_size=self.size_px)

    def pose(self, timeline: Timeline, time_s: float) -> np.ndarray:
        """Every mask vertex at ``time_s`` of ``timeline``, ``(V, 2)`` float in source-image pixels."""
        return pose_at(self.poser, timeline, time_s)

    def render(self, vertices_px: np.ndarray) -> np.ndarray:
        """The face drawn with its mask at ``vertices_px``: an ``(H, W, 3)`` uint8 RGB frame of :attr:`size_px`."""
        return self.renderer.render(vertices_px)

    def frame(self, timeline: Timeline, time_s: float) -> np.ndarray:
        """``render(pose(timeline, time_s))``."""
        return self.renderer.render(pose_at(self.poser, timeline, time_s))

    def lip_gap_px(self, vertices_px: np.ndarray) -> float:
        """The widest gap between the inner lips, in source pixels (0 when they meet)."""
        pairs = self.poser.lip_pairs
        return float(np.linalg.norm(vertices_px[pairs[:, 1]] - vertices_px[pairs[:, 0]], axis=1).max())


def draw_mask_overlay(frame: np.ndarray, vertices_px: np.ndarray, view: FaceView) -> np.ndarray:
    """The view's mask, posed at ``vertices_px`` (source-image pixels), drawn over one of its frames.

    For live display: drawn at the frame's own size (supersampled and scaled back, it took 20 ms a
    frame at 512 px, a third of a 60 fps loop's time). Returns a new ``(H, W, 3)`` uint8 RGB frame.
    """
    from imagetalk.render.overlay import draw_mesh

    face = view.face
    height, width = frame.shape[:2]
    scale = np.array([width / face.image.shape[1], height / face.image.shape[0]])
    return draw_mesh(frame, (vertices_px + 0.5) * scale - 0.5, face.mask.triangles, fixed=~view.poser.moving,
                     supersample=False)


def save_faces_preview(image: np.ndarray, faces: Sequence[FaceLandmarks], path: str | os.PathLike[str]) -> None:
    """Draw each face's box with its number (what ``--face`` takes) over ``image``; write it as PNG, atomically.

    Parameters
    ----------
    image : (H, W, 3) uint8 array
        The picture the faces were found in.
    faces : sequence of FaceLandmarks
        In the order of ``pipeline.list_faces``.
    path : path-like
        The PNG to write; nothing is left under this name if writing fails.
    """
    from imagetalk.media.image import write_png
    from imagetalk.render.overlay import draw_boxes

    write_png(path, draw_boxes(image, [face.box_px for face in faces]))
