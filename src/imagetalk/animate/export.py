"""The timeline as data: JSON in and out, Rhubarb-style viseme TSV, and a compact parameter stream.

The parameter stream is the paper's very-low-bit-rate model-based coding
(§1.1.3): instead of pixels, send how far each mask vertex has moved, frame
by frame. A receiver with the image and its mask redraws the face.
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from imagetalk.animate.emotion import EMOTIONS
from imagetalk.animate.gaze import MAX_X_DEG, MAX_Y_DEG
from imagetalk.animate.head import HEAD_LIMIT_DEG, old_head_degrees
from imagetalk.errors import TimelineFileError
from imagetalk.types import EmotionSegment, GazeKey, HeadKey, MouthKey, TimedSyllable, Timeline

__all__ = ["TIMELINE_FORMAT", "TIMELINE_VERSION", "timeline_to_json", "timeline_from_json", "visemes_tsv",
           "RHUBARB_SHAPES", "PARAMS_POSE", "ParamStream", "encode_params", "read_params", "decode_params",
           "params_json", "params_file"]

TIMELINE_FORMAT = "imagetalk.timeline"
#: The longest timeline a file may hold: four hours.
MAX_DURATION_S = 4 * 3600.0
TIMELINE_VERSION = 1

#: Our mouth shapes as Rhubarb Lip Sync's mouth letters, for 2D animators' own characters.
RHUBARB_SHAPES: Mapping[str, str] = {
    "rest": "X",  # idle
    "closed": "A",  # closed mouth: M, B, P
    "teeth": "B",  # slightly open, clenched teeth: most consonants
    "teeth_forward": "B",
    "spread": "B",  # "ee" is drawn with clenched teeth in Rhubarb's set
    "mid": "C",  # open: EH, AE
    "open": "D",  # wide open: AA
    "round": "E",  # slightly rounded: AO, ER
    "round_close": "F",  # puckered: UW, OW, W
    "lip_teeth": "G",  # upper teeth on the lower lip: F, V
}

_PARAMS_MAGIC = b"ITPS"  # Image Talk parameter stream
_PARAMS_STEP_PX = 0.125  # quantization step of vertex offsets


def _r(value: float) -> float:
    # Not rounded: JSON keeps a float exactly (its shortest repr), so --from-timeline draws the very same frames
    # (rounded to 0.1 ms and 1e-4, the head curve and the keys moved pixels by up to 2 levels).
    return float(value)


def _head(entries: list) -> tuple[HeadKey, ...]:
    """The head curve of a file: ``{"time", "yaw", "pitch", "roll", "x", "y"}`` in degrees and pixels, or an
    older file's ``[time, yaw, pitch, roll]`` lists of unitless values (:func:`old_head_degrees`)."""
    keys = []
    for entry in entries:
        if isinstance(entry, Mapping):
            keys.append(HeadKey(*(_finite(entry[name], "head") for name in ("time", "yaw", "pitch", "roll")),
                                _finite(entry.get("x", 0.0), "head"), _finite(entry.get("y", 0.0), "head")))
        else:
            time_s, yaw, pitch, roll = (_finite(v, "head") for v in entry)
            keys.append(HeadKey(time_s, *old_head_degrees(yaw, pitch, roll)))
    return tuple(keys)


def timeline_to_json(timeline: Timeline) -> dict[str, Any]:
    """The whole timeline as a JSON-ready dictionary, times in seconds.

    ``duration`` and ``syllables`` (``text, spoken, start, end, shapes``) come
    first; the rest lets :func:`timeline_from_json` rebuild it exactly.
    """
    return {
        "format": TIMELINE_FORMAT,
        "version": TIMELINE_VERSION,
        "duration": _r(timeline.duration_s),
        "syllables": [{"text": s.text, "spoken": s.spoken, "start": _r(s.start_s), "end": _r(s.end_s),
                       "shapes": list(s.shapes)} for s in timeline.syllables],
        "keys": [{"time": _r(k.time_s), "shape": k.shape, "weight": _r(k.weight)} for k in timeline.keys],
        "blinks": [_r(t) for t in timeline.blinks_s],
        "head": [{"time": _r(h.time_s), "yaw": _r(h.yaw), "pitch": _r(h.pitch), "roll": _r(h.roll), "x": _r(h.x),
                  "y": _r(h.y)} for h in timeline.head],
        "emotions": [{"start": _r(e.start_s), "end": _r(e.end_s), "name": e.name, "strength": _r(e.strength)}
                     for e in timeline.emotions],
        "jitter_px": _r(timeline.jitter_px),
        "seed": timeline.seed,
        "ease": timeline.ease,
        **({"crop": list(timeline.crop_px)} if timeline.crop_px is not None else {}),
        "gaze": [{"time": _r(g.time_s), "x": _r(g.x_deg), "y": _r(g.y_deg)} for g in timeline.gaze],
    }


def timeline_from_json(raw: Any, known_shapes: Iterable[str] = ()) -> Timeline:
    """Rebuild a timeline written by :func:`timeline_to_json`.

    Raises
    ------
    TimelineFileError
        Naming the field that is missing, mistyped, not finite or unknown.
    """
    if not isinstance(raw, dict) or raw.get("format") != TIMELINE_FORMAT:
        raise TimelineFileError("this is not an Image Talk timeline (no \"format\": \"imagetalk.timeline\"); "
                                "write one with 'imagetalk say ... --timeline OUT.json'")
    if raw.get("version") != TIMELINE_VERSION:
        raise TimelineFileError(f"timeline version {raw.get('version')!r} is not readable here (this Image Talk "
                                f"reads version {TIMELINE_VERSION}); write it again with --timeline")
    known = set(known_shapes)
    field = "duration"
    try:
        duration = _finite(raw["duration"], field)
        field = "keys"
        keys = tuple(MouthKey(_finite(k["time"], field), str(k["shape"]), _finite(k.get("weight", 1.0), field))
                     for k in raw["keys"])
        field = "syllables"
        syllables = tuple(TimedSyllable(str(s["text"]), str(s["spoken"]), _finite(s["start"], field),
                                        _finite(s["end"], field), tuple(map(str, s["shapes"])))
                          for s in raw.get("syllables", []))
        field = "blinks"
        blinks = tuple(_finite(t, field) for t in raw.get("blinks", []))
        field = "head"
        head = _head(raw.get("head", []))
        field = "emotions"
        emotions = tuple(EmotionSegment(_finite(e["start"], field), _finite(e["end"], field), str(e["name"]),
                                        _finite(e.get("strength", 1.0), field)) for e in raw.get("emotions", []))
        field = "jitter_px"
        jitter = _finite(raw.get("jitter_px", 0.0), field)
        field = "seed"
        seed = int(raw.get("seed", 0))
        field = "gaze"  # a file older than gaze has none: the eyes look into the camera
        gaze = tuple(GazeKey(_finite(g["time"], field), _finite(g["x"], field), _finite(g["y"], field))
                     for g in raw.get("gaze", []))
    except (KeyError, TypeError, ValueError) as error:
        raise TimelineFileError(f"timeline field {field!r} is missing or malformed ({error}); write the timeline "
                                "again with --timeline") from None
    times = [k.time_s for k in keys]
    if times != sorted(times):
        raise TimelineFileError("timeline field 'keys' is not in time order; sort the keys by \"time\"")
    if known:
        unknown = sorted({k.shape for k in keys} - known)
        if unknown:
            raise TimelineFileError(f"timeline field 'keys' names unknown shapes {', '.join(unknown)}; use "
                                    f"{', '.join(sorted(known))}")
    again = "write the timeline again with --timeline"
    if not 0 <= duration <= MAX_DURATION_S:
        raise TimelineFileError(f"timeline field 'duration' is {duration}; it must be 0 to {MAX_DURATION_S:.0f} s; "
                                f"{again}")
    unknown_emotions = sorted({e.name for e in emotions} - set(EMOTIONS))
    if unknown_emotions:
        raise TimelineFileError(f"timeline field 'emotions' names unknown emotions {', '.join(unknown_emotions)}; "
                                f"use {', '.join(EMOTIONS)}")
    if any(abs(v) > HEAD_LIMIT_DEG for h in head for v in (h.yaw, h.pitch, h.roll)):
        raise TimelineFileError(f"timeline field 'head' has poses outside ±{HEAD_LIMIT_DEG:.0f}° (beyond it the far "
                                f"side of the face would show its back); {again}")
    if not 0 <= jitter <= 5:
        raise TimelineFileError(f"timeline field 'jitter_px' is {jitter}; it must be 0 to 5; {again}")
    _check_gaze(gaze)
    return Timeline(duration, keys, syllables, blinks, head, emotions, jitter, seed, bool(raw.get("ease", False)),
                    _crop(raw.get("crop")), gaze)


def _check_gaze(gaze: tuple[GazeKey, ...]) -> None:
    """Gaze keys in time order, each within the eyes' range (the renderer interpolates between neighbours)."""
    times = [g.time_s for g in gaze]
    if times != sorted(times):
        raise TimelineFileError("timeline field 'gaze' is not in time order; sort the gaze keys by \"time\"")
    for g in gaze:
        if abs(g.x_deg) > MAX_X_DEG or abs(g.y_deg) > MAX_Y_DEG:
            raise TimelineFileError(f"timeline field 'gaze' looks {g.x_deg:g},{g.y_deg:g} degrees at {g.time_s:g} s; "
                                    f"x must be within ±{MAX_X_DEG:g} and y within ±{MAX_Y_DEG:g}")


def _crop(value: Any) -> tuple[int, int, int, int] | None:
    """The ``crop`` field, ``[x0, y0, x1, y1]`` in source pixels; ``None`` when absent (a file older than framing)."""
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 4 and all(type(v) is int for v in value)):
        raise TimelineFileError(f"timeline field 'crop' is {value!r}; it must be four whole numbers [x0, y0, x1, y1] "
                                "(pixels); write the timeline again with --timeline")
    x0, y0, x1, y1 = value
    if not (0 <= x0 < x1 and 0 <= y0 < y1):
        raise TimelineFileError(f"timeline field 'crop' is {value!r}; it needs 0 <= x0 < x1 and 0 <= y0 < y1; "
                                "write the timeline again with --timeline")
    return x0, y0, x1, y1


def _finite(value: Any, field: str) -> float:
    number = float(value)
    if not math.isfinite(number):
        raise ValueError(f"{value!r} in {field} is not a finite number")
    return number


def visemes_tsv(timeline: Timeline) -> str:
    """Mouth shapes in Rhubarb Lip Sync's TSV form: one ``time<TAB>letter`` line per change.

    A line is written when the dominant shape changes, at the time it takes
    over, so 2D animators can swap drawn mouths (paper §1.2).
    """
    lines, previous = [], None
    for index, key in enumerate(timeline.keys):
        shape = key.shape if key.weight >= 0.5 else "rest"
        letter = RHUBARB_SHAPES.get(shape, "X")
        if letter == previous:
            continue
        # The new shape dominates from halfway between the previous key and this one.
        earlier = timeline.keys[index - 1].time_s if index else key.time_s
        lines.append(f"{(earlier + key.time_s) / 2:.2f}\t{letter}")
        previous = letter
    lines.append(f"{timeline.duration_s:.2f}\tX")
    return "\n".join(lines) + "\n"


#: The head pose each frame of the stream carries after its offsets, in :func:`imagetalk.animate.head.head_pose`'s
#: order, and the quantization step of each: 0.01° for the turns, the offsets' 1/8 px for the shift.
PARAMS_POSE: tuple[str, ...] = ("yaw", "pitch", "roll", "x", "y")
_PARAMS_POSE_STEP = (0.01, 0.01, 0.01, _PARAMS_STEP_PX, _PARAMS_STEP_PX)


@dataclass(frozen=True, eq=False)
class ParamStream:
    """A decoded parameter stream (:func:`read_params`).

    Attributes
    ----------
    header : dict
        ``fps``, ``frames``, ``vertices``, ``step_px`` and, in a stream with the head pose, ``pose`` (its names)
        and ``pose_step`` (degrees, degrees, degrees, pixels, pixels).
    offsets_px : (F, V, 2) float array
        Each frame's vertex positions minus the neutral ones, in image pixels (head motion included).
    poses : (F, 5) float array or None
        Each frame's head pose, ``(yaw_deg, pitch_deg, roll_deg, x_px, y_px)`` as
        :func:`imagetalk.animate.head.head_pose` gives it; ``None`` for a stream written before the pose was
        carried (it does not say how the head was turned, which is not the same as a still head).
    """

    header: dict[str, Any]
    offsets_px: np.ndarray
    poses: np.ndarray | None


def _quantized(values: np.ndarray, steps: np.ndarray | float) -> np.ndarray:
    return np.round(values / steps).astype(np.int32)


def encode_params(offsets_px: Iterable[np.ndarray], fps: int,
                  poses: Iterable[Sequence[float]] | None = None) -> bytes:
    """Per-frame vertex offsets (and head poses), quantized, delta-coded and compressed.

    Parameters
    ----------
    offsets_px : iterable of (V, 2) float arrays
        Each frame's vertex positions minus the neutral ones, in image pixels.
    fps : int
        Frames per second.
    poses : iterable of (yaw_deg, pitch_deg, roll_deg, x_px, y_px), optional
        Each frame's head pose (:func:`imagetalk.animate.head.head_pose`), one per offset frame; quantized to
        0.01° and 1/8 px. Without it the stream is written as before the pose was carried.

    Returns
    -------
    bytes
        ``ITPS`` magic, a JSON header length and header, then zlib-compressed int16 frame-to-frame differences:
        per frame the ``V * 2`` offsets, then (with ``poses``) the five pose values.

    Raises
    ------
    ValueError
        If ``poses`` has not one pose per frame.
    """
    pose_steps = np.array(_PARAMS_POSE_STEP)
    frames: Iterable[tuple[np.ndarray, Any]] = (zip(offsets_px, poses, strict=True) if poses is not None
                                                else ((frame, None) for frame in offsets_px))
    previous: np.ndarray | None = None
    chunks = []
    count = vertices = 0
    for frame, pose in frames:
        offsets = _quantized(np.asarray(frame, dtype=float), _PARAMS_STEP_PX)
        quantized = offsets.ravel()
        if pose is not None:
            # The pose rides in the same record as the offsets, so a receiver can still draw frame by frame.
            quantized = np.concatenate([quantized, _quantized(np.asarray(pose, dtype=float), pose_steps)])
        delta = quantized if previous is None else quantized - previous
        chunks.append(np.clip(delta, -32768, 32767).astype("<i2").tobytes())
        previous, count, vertices = quantized, count + 1, len(offsets)
    header: dict[str, Any] = {"fps": fps, "frames": count, "vertices": vertices, "step_px": _PARAMS_STEP_PX}
    if poses is not None:
        header |= {"pose": list(PARAMS_POSE), "pose_step": list(_PARAMS_POSE_STEP)}
    data = json.dumps(header).encode()
    return _PARAMS_MAGIC + struct.pack("<I", len(data)) + data + zlib.compress(b"".join(chunks), 9)


def read_params(data: bytes) -> ParamStream:
    """Read :func:`encode_params`' output back: header, offsets and, if the stream carries them, head poses.

    Raises
    ------
    TimelineFileError
        If ``data`` is not a parameter stream, or is cut short or damaged.
    """
    if data[:4] != _PARAMS_MAGIC:
        raise TimelineFileError("not an Image Talk parameter stream (no ITPS magic)")
    try:
        (length,) = struct.unpack("<I", data[4:8])
        header = json.loads(data[8:8 + length])
        frames, vertices = int(header["frames"]), int(header["vertices"])
        pose = header.get("pose")  # a stream older than the pose has none
        width = 2 * vertices + (len(pose) if pose else 0)
        deltas = np.frombuffer(zlib.decompress(data[8 + length:]), dtype="<i2").astype(np.int32)
        values = np.cumsum(deltas.reshape(frames, width), axis=0)
        offsets = values[:, :2 * vertices].reshape(frames, vertices, 2) * float(header["step_px"])
        poses = values[:, 2 * vertices:] * np.array(header["pose_step"], dtype=float) if pose else None
    except (struct.error, ValueError, KeyError, TypeError, zlib.error) as error:
        raise TimelineFileError(f"the parameter stream is cut short or damaged ({error}); write it again with "
                                "--params") from None
    return ParamStream(header, offsets, poses)


def decode_params(data: bytes) -> tuple[dict[str, Any], np.ndarray]:
    """Read :func:`encode_params`' output back: the header and (frames, V, 2) offsets in pixels.

    :func:`read_params` gives the head poses too.
    """
    stream = read_params(data)
    return stream.header, stream.offsets_px


def params_json(offsets_px: Iterable[np.ndarray], fps: int,
                poses: Iterable[Sequence[float]] | None = None) -> dict[str, Any]:
    """The same stream as JSON: per frame, the quantized offsets as integers of 1/8 px.

    With ``poses``, ``"head"`` holds each frame's ``[yaw, pitch, roll, x, y]`` as integers of ``"pose_step"``
    (0.01°, 0.01°, 0.01°, 1/8 px, 1/8 px).
    """
    offsets = [np.asarray(f, dtype=float) for f in offsets_px]
    frames = [_quantized(f, _PARAMS_STEP_PX).ravel().tolist() for f in offsets]
    result: dict[str, Any] = {"fps": fps, "step_px": _PARAMS_STEP_PX,
                              "vertices": len(frames[0]) // 2 if frames else 0, "frames": frames}
    if poses is not None:
        steps = np.array(_PARAMS_POSE_STEP)
        head = [_quantized(np.asarray(p, dtype=float), steps).tolist() for p in poses]
        if len(head) != len(frames):
            raise ValueError(f"{len(head)} head poses for {len(frames)} frames; give one per frame")
        result |= {"pose": list(PARAMS_POSE), "pose_step": list(_PARAMS_POSE_STEP), "head": head}
    return result


def params_file(offsets_px: Iterable[np.ndarray], fps: int, poses: Iterable[Sequence[float]] | None = None,
                as_json: bool = False) -> bytes:
    """The parameter stream as a file's bytes: :func:`encode_params`, or with ``as_json`` :func:`params_json`
    (ASCII JSON) for ``--params OUT.json``."""
    if as_json:
        return json.dumps(params_json(offsets_px, fps, poses)).encode()
    return encode_params(offsets_px, fps, poses)
