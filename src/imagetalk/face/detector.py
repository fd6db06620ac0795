"""BlazeFace face detection maths, as in mediapipe's face_detection graphs (no model is run here).

The detector's options (input size, anchor strides, score threshold), its SSD
anchors, the decoding of its raw output into boxes and keypoints, and
mediapipe's weighted non-maximum suppression. :mod:`imagetalk.face.landmarks`
runs the models and uses these.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Detection", "KEYPOINTS", "SHORT_RANGE", "FULL_RANGE"]

#: Keypoint order of BlazeFace detections.
KEYPOINTS = ("right_eye", "left_eye", "nose_tip", "mouth", "right_ear", "left_ear")


@dataclass(frozen=True)
class _DetectorSpec:
    """The options mediapipe's face_detection_*.pbtxt give the detector calculators."""

    file: str
    input_size: int
    strides: tuple[int, ...]
    anchors_per_layer: int  # one aspect ratio 1.0 (+1 interpolated scale when 2)
    min_score: float
    nms_iou: float = 0.3


SHORT_RANGE = _DetectorSpec(
    file="face_detection_short_range.tflite",
    input_size=128,
    strides=(8, 16, 16, 16),
    anchors_per_layer=2,
    min_score=0.5,
)
FULL_RANGE = _DetectorSpec(
    file="face_detection_full_range_sparse.tflite",
    input_size=192,
    strides=(4,),
    anchors_per_layer=1,
    min_score=0.6,
)


def _anchors(spec: _DetectorSpec) -> np.ndarray:
    """Anchor centres (N, 2) in normalized input coordinates.

    With ``fixed_anchor_size`` every anchor is 1x1, so only the centres matter.
    Consecutive layers with the same stride share one grid, as in mediapipe's
    SsdAnchorsCalculator: their anchors are emitted together, cell by cell.
    """
    centres = []
    i = 0
    strides = spec.strides
    while i < len(strides):
        j = i
        while j < len(strides) and strides[j] == strides[i]:
            j += 1
        per_cell = spec.anchors_per_layer * (j - i)
        grid = int(np.ceil(spec.input_size / strides[i]))
        ys, xs = np.mgrid[0:grid, 0:grid]
        cell = np.stack([(xs + 0.5) / grid, (ys + 0.5) / grid], axis=-1).reshape(-1, 2)
        centres.append(np.repeat(cell, per_cell, axis=0))
        i = j
    return np.concatenate(centres).astype(np.float64)


@dataclass(frozen=True)
class Detection:
    """One face found by the detector, in image pixels.

    Attributes
    ----------
    box_px : (4,) float array
        ``x, y, w, h`` of the face box.
    keypoints_px : (6, 2) float array
        x, y of the six keypoints, in :data:`KEYPOINTS` order.
    score : float
        Detector confidence in [0, 1].
    """

    box_px: np.ndarray
    keypoints_px: np.ndarray
    score: float


def _iou(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one ``x0, y0, x1, y1`` box against many."""
    ix0 = np.maximum(box[0], boxes[:, 0])
    iy0 = np.maximum(box[1], boxes[:, 1])
    ix1 = np.minimum(box[2], boxes[:, 2])
    iy1 = np.minimum(box[3], boxes[:, 3])
    inter = np.clip(ix1 - ix0, 0, None) * np.clip(iy1 - iy0, 0, None)
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + areas - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def _weighted_nms(
    boxes: np.ndarray, keypoints: np.ndarray, scores: np.ndarray, iou: float
) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """mediapipe's WEIGHTED non-max suppression.

    The best remaining detection absorbs every other one overlapping it by more
    than ``iou``; the merged box and keypoints are the score-weighted mean of the
    group (steadier than keeping only the best), the score is the best one's.
    """
    order = np.argsort(-scores)
    boxes, keypoints, scores = boxes[order], keypoints[order], scores[order]
    alive = np.ones(len(scores), dtype=bool)
    out = []
    for k in range(len(scores)):
        if not alive[k]:
            continue
        group = alive & (_iou(boxes[k], boxes) > iou)
        group[k] = True
        w = scores[group][:, None]
        box = (boxes[group] * w).sum(0) / w.sum()
        kps = (keypoints[group].reshape(int(group.sum()), -1) * w).sum(0) / w.sum()
        out.append((box, kps.reshape(-1, 2), float(scores[k])))
        alive &= ~group
    return out


def _decode(raw: np.ndarray, logits: np.ndarray, anchors: np.ndarray, spec: _DetectorSpec, side: int, left: int,
            top: int) -> list[Detection]:
    """Detections from the model's raw output for a ``side`` x ``side`` letterbox of the image.

    Parameters
    ----------
    raw : (N, 16) float64 array
        Per anchor: box centre offset and size, then six keypoints, in input pixels.
    logits : (N,) float64 array
        Per anchor: the face score before the sigmoid.
    anchors : (N, 2) float array
        Anchor centres, from :func:`_anchors`.
    spec : _DetectorSpec
        The detector that gave them.
    side, left, top : int
        The letterbox's side and the image's offset in it, in image pixels.

    Returns
    -------
    list of Detection
        Best score first, in image pixels; boxes of at most 1 px are dropped.
    """
    size = spec.input_size
    scores = 1.0 / (1.0 + np.exp(-np.clip(logits, -100.0, 100.0)))
    keep = scores >= spec.min_score
    if not keep.any():
        return []
    raw, anc, scores = raw[keep], anchors[keep], scores[keep]
    # Fixed-size anchors: offsets are in input pixels, relative to the anchor centre.
    cx = raw[:, 0] / size + anc[:, 0]
    cy = raw[:, 1] / size + anc[:, 1]
    bw = raw[:, 2] / size
    bh = raw[:, 3] / size
    boxes = np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], axis=1)
    kps = raw[:, 4:16].reshape(-1, 6, 2) / size + anc[:, None, :]

    dets = []
    for box, kp, score in _weighted_nms(boxes, kps, scores, spec.nms_iou):
        box_px = box * side - np.array([left, top, left, top], dtype=np.float64)
        kp_px = kp * side - np.array([left, top], dtype=np.float64)
        xywh = np.array([box_px[0], box_px[1], box_px[2] - box_px[0], box_px[3] - box_px[1]])
        if xywh[2] <= 1 or xywh[3] <= 1:
            continue
        dets.append(Detection(box_px=xywh, keypoints_px=kp_px, score=score))
    return dets
