"""The face's view: one face posed at any time of any timeline, and drawn at one size.

A :class:`FaceView` is built once per face, output size and expression pool. Front ends own their
clock and their timelines and ask the view for ``pose(timeline, t)`` and ``render(vertices)``;
swapping timelines rebuilds nothing. This is where the animate stage (what moves, when) meets the
face stage (where the mask lies on the picture) and the render stage (the pixels).
"""

from __future__ import annotations

import dataclasses
import functools
import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from imagetalk.animate.emotion import emotion_weights
from imagetalk.animate.head import (
    HeadShape,
    back_depth,
    eye_direction,
    head_pose,
    head_shape,
    move_head,
    order_depth,
)
from imagetalk.animate.life import blink_weight, perturb
from imagetalk.animate.pose import blend_offsets, mouth_weights, tongue_at
from imagetalk.animate.visemes import SHAPES
from imagetalk.face.articulation import jaw_offsets
from imagetalk.face.mask import depth_px, expression_to_image, load_expressions, load_talk_mask
from imagetalk.framing import FRAMINGS, default_framing, frame_box, framed, framing_of, output_size
from imagetalk.types import GAZE_MAX_DEG, IRIS_TRAVEL, ExpressionPool, Face, FaceLandmarks, TalkMask, Timeline

if TYPE_CHECKING:
    from imagetalk.render.face import FaceRenderer

__all__ = ["FaceView", "Poser", "pose_at", "depth_at", "output_size", "draw_mask_overlay", "FRAMINGS", "frame_box",
           "default_framing", "framed", "framing_of", "save_faces_preview", "mouth_parameters",
           "eye_parameters"]

#: Mouth shapes that close the lips: emotions may not part the lips while these are shown.
_LIP_CLOSING = frozenset({"closed", "lip_teeth"})
_MOUTH_SHAPES = frozenset(SHAPES)
#: The shapes that close their share of a picture's open mouth: every mouth shape but the picture's own
#: rest, and the relaxed mouth of the pauses between syllables.
_CLOSABLE = (_MOUTH_SHAPES - {"rest"}) | {"semi_neutral"}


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
    head: HeadShape
    closing: dict[str, float]
    lid_follow: np.ndarray | None = None

    @classmethod
    def for_face(cls, face: Face, pool: ExpressionPool | None = None) -> Poser:
        generic = load_talk_mask()
        pool = pool or load_expressions()
        upper, lower = generic.groups["inner_lip_upper"], generic.groups["inner_lip_lower"]
        moving = generic.roles == "face"
        oval = face.mask.vertices_px[list(generic.groups["face_oval"])]
        centre, radius = oval.mean(axis=0), float(np.ptp(oval[:, 0])) / 2 or 1.0
        share = _open_jaw_share(face, generic)
        if share > 0.0:
            # A picture with its jaw already open has less of its travel left: adding a full open ``a`` to
            # it makes a yawn, not speech. The shapes scale together, so each still closes its share.
            keep = 1.0 - _OPEN_JAW_SPENT * share
            pool = dataclasses.replace(pool, offsets={name: offsets * keep if name in _CLOSABLE else offsets
                                                      for name, offsets in pool.offsets.items()})
        return cls(face, pool, np.array(list(zip(upper, lower, strict=True))), moving, centre, radius,
                   _closure(face, generic, share),
                   _head_shape(face, generic, pool), _closing(pool, generic.groups),
                   _lid_follow(face, generic.groups))


def _head_shape(face: Face, generic: TalkMask, pool: ExpressionPool) -> HeadShape:
    """The face's depth (the generic mask's, scaled to it) and the pivot of its turns, folding nothing when
    turned, neutral or showing a mouth shape at full weight."""
    moving = generic.roles == "face"
    nose_tip = int(np.flatnonzero(generic.landmark_ids == 1)[0])
    width = face.mask.size_norm[0] * face.mask.image_size_px[0]
    shapes = [expression_to_image(face.mask, pool.offsets[name]) for name in _CLOSABLE if name in pool.offsets]
    depth = depth_px(face.mask, generic).copy()
    # Lips that meet (b p m) must still meet when the head nods: each upper lip vertex and the lower one it
    # closes on take one depth, so no turn can part them.
    groups = generic.groups
    for upper, lower in (("inner_lip_upper", "inner_lip_lower"), ("outer_lip_upper", "outer_lip_lower")):
        pair = np.array([groups[upper], groups[lower]])
        depth[pair] = depth[pair].mean(axis=0)
    return head_shape(face.mask.vertices_px, depth, moving, nose_tip, width, face.mask.triangles, shapes)


def _closing(pool: ExpressionPool, groups: dict[str, tuple[int, ...]]) -> dict[str, float]:
    """How much of a source's open mouth each mouth shape closes, 0 to 1: 1 for b p m, 0 for the widest.

    A shape's own opening (its lower inner lip's drop below the upper one, mask units) over the widest
    shape's: the closed shapes close the photo's parted lips entirely, an open ``a`` keeps all of the
    photo's opening and adds its own, so a smiling photo opens beyond its smile, and every shape between
    keeps its share. Linear in the weights, as the expressions are.
    """
    upper, lower = groups["inner_lip_upper"][1:-1], groups["inner_lip_lower"][1:-1]
    openings = {name: float(np.mean(offsets[list(lower), 1] - offsets[list(upper), 1]))
                for name, offsets in pool.offsets.items() if name in _CLOSABLE}
    widest = max(max(openings.values(), default=0.0), 1e-9)
    return {name: float(np.clip(1.0 - opening / widest, 0.0, 1.0)) for name, opening in openings.items()}


def _lid_follow(face: Face, groups: dict[str, tuple[int, ...]]) -> np.ndarray | None:
    """Pixels each upper lid vertex moves per unit of sin(vertical gaze): a third of the iris's travel,
    up for an upward look, most in the middle of the lid and none at its corners. None without irises."""
    follow = np.zeros_like(face.mask.vertices_px)
    for name, iris in zip(("right_eye", "left_eye"), face.mask.irises, strict=False):
        if iris is None:
            continue
        lid = list(groups[f"{name}_upper"])
        along = np.sin(np.linspace(0.0, np.pi, len(lid)))
        # The iris travels IRIS_TRAVEL x its diameter x sin(angle) (render.eyes); up is -y in the picture.
        follow[lid, 1] = -(1.0 / 3.0) * IRIS_TRAVEL * 2.0 * iris.radius_px * along
    return follow if follow.any() else None


#: A picture's mouth open by more than this share of its width (a speaking photo, not a smile) has its
#: jaw open: closing it turns the jaw up. Between the two the jaw does part of the closing.
_JAW_OPEN_FROM, _JAW_OPEN_FULL = 0.15, 0.4

#: How much of the mouth shapes' travel a picture with its jaw fully open has already spent: its open
#: ``a`` adds four fifths of a closed mouth's (about 14 of 18 degrees) to the picture's own opening.
#: Measured on the open photos the lips then part 0.06-0.17 eye distances further, where a full ``a``
#: reads as a yawn.
_OPEN_JAW_SPENT = 0.2


def _lip_gap_and_width(face: Face, groups: dict[str, tuple[int, ...]]) -> tuple[float, float]:
    """The picture's gap between its inner lips at their middle, and its mouth's width (pixels)."""
    vertices = face.mask.vertices_px
    upper, lower = list(groups["inner_lip_upper"]), list(groups["inner_lip_lower"])
    middle = slice(len(upper) // 2 - 1, len(upper) // 2 + 2)
    gap = float(np.mean(vertices[lower[middle], 1] - vertices[upper[middle], 1]))
    return gap, float(np.ptp(vertices[list(groups["outer_lip_upper"]), 0])) or 1.0


def _open_jaw_share(face: Face, generic: TalkMask) -> float:
    """0 for a picture with its teeth together (closed or smiling), rising to 1 for a jaw open wide."""
    gap, width = _lip_gap_and_width(face, generic.groups)
    return float(np.clip((gap / width - _JAW_OPEN_FROM) / (_JAW_OPEN_FULL - _JAW_OPEN_FROM), 0.0, 1.0))


def _closure(face: Face, generic: TalkMask, jaw_share: float) -> np.ndarray:
    """Offsets (pixels) that close a mouth the source shows open: a smile with teeth, a speaking photo.

    The mouth shapes are offsets from a closed mouth. On a face whose picture has parted lips, each
    shape adds its share of this closure (:func:`_closing`), so the lips still meet for b p m; at rest
    the picture is shown as it is. A mouth open wide in the picture has its jaw open: the jaw turns up
    about its hinge (as :func:`imagetalk.face.articulation.jaw_offsets`) to close most of the gap, so
    the chin rises with it and each lip keeps its own red unstretched; the lips then meet along their
    whole width, each inner edge going half the rest of the way and its outer edge with it. A smile
    (teeth together, lips parted) closes by the lips alone.
    """
    groups = generic.groups
    vertices = face.mask.vertices_px
    upper, lower = list(groups["inner_lip_upper"]), list(groups["inner_lip_lower"])
    middle = slice(len(upper) // 2 - 1, len(upper) // 2 + 2)
    gap, _ = _lip_gap_and_width(face, groups)
    closure = np.zeros_like(vertices)
    if gap <= 0.0:
        return closure
    if jaw_share > 0.0 and generic.depth is not None:
        per_degree = expression_to_image(face.mask, jaw_offsets(generic.vertices, groups, generic.depth, 1.0))
        per_degree = per_degree - vertices
        drop = float(np.mean(per_degree[lower[middle], 1] - per_degree[upper[middle], 1]))
        if drop > 1e-6:
            degrees = -0.9 * jaw_share * gap / drop
            closure = expression_to_image(face.mask, jaw_offsets(generic.vertices, groups, generic.depth,
                                                                   degrees)) - vertices
    closed = vertices + closure
    for name, outer, partner in (("inner_lip_upper", "outer_lip_upper", "inner_lip_lower"),
                                 ("inner_lip_lower", "outer_lip_lower", "inner_lip_upper")):
        for index, (own, other) in enumerate(zip(groups[name], groups[partner], strict=True)):
            meet = (closed[other] - closed[own]) / 2
            closure[own] += meet
            # The outer edge goes with the inner one, so the lip is moved whole, not stretched thin.
            closure[groups[outer][index]] += meet
    return closure


def _weights(timeline: Timeline, time_s: float) -> tuple[dict[str, float], frozenset[str]]:
    """Each key frame's weight at ``time_s`` (mouth shapes, the blink, the emotions), and the emotions held."""
    weights = mouth_weights(timeline, time_s)
    blink = blink_weight(timeline.blinks_s, time_s)
    if blink > 0:
        weights["blink"] = blink
    held = emotion_weights(timeline.emotions, time_s)
    weights.update(held)
    return weights, frozenset(held)


def _eyes(poser: Poser, timeline: Timeline, time_s: float, weights: dict[str, float] | None = None
          ) -> tuple[float, float]:
    """Where the eyes turn in the face: :func:`eye_direction`, plus each held key frame's gaze (the pool's
    ``gaze``) by its weight, held inside :data:`GAZE_MAX_DEG`. A key frame's gaze is part of the expression,
    so it shows with the gaze model off too."""
    x, y = eye_direction(timeline, time_s)
    turns = poser.pool.gaze
    if turns:
        weights = _weights(timeline, time_s)[0] if weights is None else weights
        for name, weight in weights.items():
            if name in turns:
                x, y = x + weight * turns[name][0], y + weight * turns[name][1]
    max_x, max_y = GAZE_MAX_DEG
    return float(min(max(x, -max_x), max_x)), float(min(max(y, -max_y), max_y))


def pose_at(poser: Poser, timeline: Timeline, time_s: float) -> np.ndarray:
    """Every mask vertex, in image pixels, at ``time_s``: a pure function of the timeline.

    The mouth key frames, the blink and the emotions blend as expression
    offsets (paper §2.1-§2.2); head motion and perturbation then move the
    face inside its fixed guard ring (§5.3, §5.5).
    """
    weights, held = _weights(timeline, time_s)
    offsets = blend_offsets(poser.pool, weights, poser.lip_pairs, _LIP_CLOSING, held)
    vertices = expression_to_image(poser.face.mask, offsets)
    if poser.lid_follow is not None and (timeline.gaze or poser.pool.gaze):
        # The upper lid follows the eye up and down by a third of the iris's travel (it rests on the ball).
        _x_deg, y_deg = _eyes(poser, timeline, time_s, weights)
        vertices = vertices + np.sin(np.radians(y_deg)) * poser.lid_follow
    closing = sum(w * poser.closing.get(name, 0.0) for name, w in weights.items())
    if closing:
        vertices = vertices + min(closing, 1.0) * poser.closure_px
    vertices = move_head(vertices, poser.head, head_pose(timeline.head, time_s))
    vertices = perturb(vertices, poser.moving, poser.centre_px, poser.radius_px, time_s, timeline.jitter_px,
                       timeline.seed)
    # A face that touches the picture's edge (a chin on the bottom row) must not be pulled past it: what lies
    # beyond the edge is unknown, and sampling it smears the edge row into streaks.
    width, height = poser.face.mask.image_size_px
    vertices[poser.moving] = np.minimum(np.maximum(vertices[poser.moving], 0.0), (width - 1.0, height - 1.0))
    return vertices


def depth_at(poser: Poser, timeline: Timeline, time_s: float) -> np.ndarray:
    """Every mask vertex's depth at ``time_s`` (pixels, larger is farther): the order the renderer draws in.

    The head's turn at ``time_s`` (:func:`~imagetalk.animate.head.order_depth`) of the *neutral* vertices:
    the expressions move a vertex a few pixels across the picture, which changes its depth after a turn
    of at most :data:`~imagetalk.animate.head.HEAD_LIMIT_DEG` by a fraction of that, far less than the
    depth between the nose's side and the cheek it may cover. So the order costs one turn, no pose.
    """
    yaw, pitch, *_rest = head_pose(timeline.head, time_s)
    return order_depth(poser.face.mask.vertices_px, poser.head, yaw, pitch)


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
    crop_px : (int, int, int, int)
        The half-open ``(x0, y0, x1, y1)`` box of the image the frames show, in image pixels (steady:
        see :func:`frame_box`); only it is drawn.

    Examples
    --------
    >>> view = FaceView.of(face, size=512)  # doctest: +SKIP
    >>> frame = view.render(view.pose(timeline, 1.25))  # doctest: +SKIP
    """

    face: Face
    poser: Poser
    size_px: tuple[int, int]
    crop_px: tuple[int, int, int, int]

    @classmethod
    def of(cls, face: Face, size: int | None = None, pool: ExpressionPool | None = None,
           crop_px: tuple[int, int, int, int] | None = None) -> FaceView:
        """The view of ``face``: frames of long side ``size`` showing ``crop_px`` (the whole image if ``None``),
        the expressions ``pool`` (packaged if ``None``)."""
        height, width = face.image.shape[:2]
        crop = tuple(int(v) for v in crop_px) if crop_px is not None else (0, 0, width, height)
        return cls(face, Poser.for_face(face, pool), output_size(face, size, crop), crop)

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
            brows=[_brow_lower(groups["right_brow"]), _brow_lower(groups["left_brow"])],
            irises=[None if iris is None else (iris.centre_px, iris.radius_px) for iris in mask.irises],
            skull=groups["nose"], output_size=self.size_px, crop_px=self.crop_px)

    def pose(self, timeline: Timeline, time_s: float) -> np.ndarray:
        """Every mask vertex at ``time_s`` of ``timeline``, ``(V, 2)`` float in source-image pixels."""
        return pose_at(self.poser, timeline, time_s)

    def tongue(self, timeline: Timeline, time_s: float) -> float:
        """How far the tongue's tip has come forward at ``time_s``, 0 to 1 (l, n, d, t and a final -n)."""
        return tongue_at(timeline, time_s)

    def gaze(self, timeline: Timeline, time_s: float) -> tuple[float, float]:
        """Where the eyes turn in the face at ``time_s``, degrees: x towards the image's right, y up.

        The gaze model's direction in the face (:func:`imagetalk.animate.head.eye_direction`) plus the gaze of
        each key frame held (``pool.gaze``, by its weight), within :data:`imagetalk.types.GAZE_MAX_DEG`."""
        return _eyes(self.poser, timeline, time_s)

    def depth(self, timeline: Timeline, time_s: float) -> np.ndarray:
        """Every mask vertex's depth at ``time_s`` (``(V,)`` pixels, larger is farther), see :func:`depth_at`."""
        return depth_at(self.poser, timeline, time_s)

    def head_turn(self, timeline: Timeline, time_s: float) -> tuple[float, float]:
        """The head's yaw and pitch at ``time_s``, degrees: what turns the depth (:meth:`depth`)."""
        yaw, pitch, *_rest = head_pose(timeline.head, time_s)
        return yaw, pitch

    def depth_parameters(self) -> dict:
        """What the web page's depth test needs to turn the face's depth as :meth:`depth` does, in numbers.

        ``depth`` and ``weight`` per vertex (:class:`~imagetalk.animate.head.HeadShape`), ``pivot``
        ``[x, y, z]`` and ``back`` (where the guard ring lies, :func:`~imagetalk.animate.head.back_depth`),
        pixels; the page turns the neutral vertices by each frame's :meth:`head_turn`.
        """
        shape = self.poser.head
        return {"depth": np.round(shape.depth_px, 3).tolist(), "weight": np.round(shape.weight, 4).tolist(),
                "pivot": [round(float(v), 3) for v in shape.pivot_px],
                "back": round(back_depth(self.face.mask.vertices_px, shape) if shape.back_px is None
                              else shape.back_px, 3)}

    def render(self, vertices_px: np.ndarray, tongue_forward: float = 0.0,
               gaze_deg: tuple[float, float] = (0.0, 0.0), depth_px: np.ndarray | None = None) -> np.ndarray:
        """The face drawn with its mask at ``vertices_px``: an ``(H, W, 3)`` uint8 RGB frame of :attr:`size_px`.

        ``tongue_forward`` (0 to 1) raises the tongue's tip behind the upper teeth, see :meth:`tongue`;
        ``gaze_deg`` turns the eyes, see :meth:`gaze`; ``depth_px`` (:meth:`depth`) draws the nearer
        triangle where two overlap (none: in the mask's order).
        """
        return self.renderer.render(vertices_px, tongue_forward=tongue_forward, gaze_deg=gaze_deg, depth_px=depth_px)

    def frame(self, timeline: Timeline, time_s: float) -> np.ndarray:
        """``render(pose(t), tongue(t), gaze(t), depth(t))`` of ``timeline`` at ``t = time_s``."""
        return self.renderer.render(pose_at(self.poser, timeline, time_s), tongue_forward=tongue_at(timeline, time_s),
                                    gaze_deg=_eyes(self.poser, timeline, time_s),
                                    depth_px=depth_at(self.poser, timeline, time_s))

    def frames(self, timeline: Timeline, times_s: Sequence[float], threads: int | None = None) -> Iterator[np.ndarray]:
        """:meth:`frame` at each of ``times_s``, in order, drawn on ``threads`` threads at once (the cores, at
        most four, if ``None``): the same frames, bit for bit, as one by one (:func:`imagetalk.drawing.draw_frames`)."""
        from imagetalk.drawing import draw_frames

        return draw_frames(self, timeline, times_s, threads)

    def lip_gap_px(self, vertices_px: np.ndarray) -> float:
        """The widest gap between the inner lips, in source pixels (0 when they meet)."""
        pairs = self.poser.lip_pairs
        return float(np.linalg.norm(vertices_px[pairs[:, 1]] - vertices_px[pairs[:, 0]], axis=1).max())


def _brow_lower(brow: Sequence[int]) -> list[int]:
    """A brow group's lower edge: the mask lists its upper edge outer to inner, then its lower edge back."""
    return list(brow[5:]) + list(brow[:1])


def mouth_parameters(face: Face) -> dict:
    """The mouth interior of ``face`` as the video paints it, in numbers for the web page's shader.

    Found by the video renderer's own code (:meth:`imagetalk.render.mouth.MouthInterior.web_parameters`) on
    the whole picture: the colours and the carried interior do not depend on the crop or the frame size.
    """
    from imagetalk.render.mouth import MouthInterior

    groups = load_talk_mask().groups
    neutral = np.asarray(face.mask.vertices_px, np.float64)
    mouth = MouthInterior(np.ascontiguousarray(face.image), neutral, groups["inner_lip_upper"],
                          groups["inner_lip_lower"], groups["outer_lip_upper"], groups["outer_lip_lower"],
                          np.ones(2), neutral, groups["nose"])
    return mouth.web_parameters()


def eye_parameters(face: Face) -> list[dict | None]:
    """Each eye of ``face`` (right, then left) as the video paints it, in numbers and images for the page's shader.

    Found by the video renderer's own code (:meth:`imagetalk.render.eyes.Eye.web_parameters`) on the whole
    picture at its own size, as the renderer's eyes are set up (the crop and frame size only map them).
    """
    from imagetalk.render.eyes import Eye

    groups = load_talk_mask().groups
    mask = face.mask
    neutral = np.asarray(mask.vertices_px, np.float64)
    image = np.ascontiguousarray(face.image)
    eyes: list[dict | None] = []
    for index, name in enumerate(("right_eye", "left_eye")):
        iris = mask.irises[index] if index < len(mask.irises) else None
        brow = _brow_lower(groups[name.replace("eye", "brow")])
        eye = Eye(image, neutral, groups[f"{name}_upper"], groups[f"{name}_lower"], brow, np.ones(2), neutral,
                  None if iris is None else (iris.centre_px, iris.radius_px))
        eyes.append(eye.web_parameters())
    return eyes


def draw_mask_overlay(frame: np.ndarray, vertices_px: np.ndarray, view: FaceView) -> np.ndarray:
    """The view's mask, posed at ``vertices_px`` (source-image pixels), drawn over one of its frames.

    For live display: drawn at the frame's own size (supersampled and scaled back, it took 20 ms a
    frame at 512 px, a third of a 60 fps loop's time). Returns a new ``(H, W, 3)`` uint8 RGB frame.
    """
    from imagetalk.render.overlay import draw_mesh

    height, width = frame.shape[:2]
    x0, y0, x1, y1 = view.crop_px
    scale = np.array([width / (x1 - x0), height / (y1 - y0)])
    return draw_mesh(frame, (vertices_px - (x0, y0) + 0.5) * scale - 0.5, view.face.mask.triangles,
                     fixed=~view.poser.moving, supersample=False)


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
