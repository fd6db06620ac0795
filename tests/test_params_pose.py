"""The parameter stream carries each frame's head pose next to its vertex offsets."""

from __future__ import annotations

import json
import struct
import zlib

import numpy as np
import pytest

from imagetalk.animate.export import PARAMS_POSE, decode_params, encode_params, params_json, read_params
from imagetalk.animate.head import head_pose
from imagetalk.cli import main
from imagetalk.errors import TimelineFileError
from imagetalk.pipeline import load_timeline

# Half a quantization step of each pose value (0.01° for the turns, 1/8 px for the shift), and of an offset.
POSE_TOLERANCE = np.array([0.005, 0.005, 0.005, 0.0625, 0.0625]) + 1e-9
OFFSET_TOLERANCE = 0.0625 + 1e-9


def random_stream(frames: int = 40, vertices: int = 7, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    offsets = rng.normal(0.0, 3.0, (frames, vertices, 2))
    poses = np.column_stack([rng.uniform(-14, 14, (frames, 3)), rng.uniform(-20, 20, (frames, 2))])
    return offsets, poses


def test_pose_round_trips_within_its_quantization_step():
    offsets, poses = random_stream()
    stream = read_params(encode_params(offsets, 25, poses))
    assert stream.header["pose"] == list(PARAMS_POSE) == ["yaw", "pitch", "roll", "x", "y"]
    assert stream.header["pose_step"] == [0.01, 0.01, 0.01, 0.125, 0.125]
    assert stream.poses.shape == (40, 5)
    assert (np.abs(stream.poses - poses) <= POSE_TOLERANCE).all()
    assert np.abs(stream.offsets_px - offsets).max() <= OFFSET_TOLERANCE
    header, decoded = decode_params(encode_params(offsets, 25, poses))  # the old reader's answer is unchanged
    assert header["frames"] == 40 and header["vertices"] == 7
    np.testing.assert_array_equal(decoded, stream.offsets_px)


def test_pose_in_the_json_stream_is_integers_of_its_step():
    offsets, poses = random_stream(frames=5)
    raw = json.loads(json.dumps(params_json(offsets, 25, poses)))
    assert len(raw["head"]) == len(raw["frames"]) == 5
    assert all(type(v) is int for frame in raw["head"] for v in frame)
    assert (np.abs(np.array(raw["head"]) * raw["pose_step"] - poses) <= POSE_TOLERANCE).all()
    with pytest.raises(ValueError, match="one per frame"):
        params_json(offsets, 25, poses[:4])
    with pytest.raises(ValueError):
        encode_params(offsets, 25, poses[:4])


def test_a_stream_without_the_pose_still_decodes():
    offsets, _poses = random_stream(frames=6, vertices=3)
    # Built by hand as the format was before the pose: a header without "pose", then only the offsets' deltas.
    quantized = np.round(offsets / 0.125).astype(np.int32)
    deltas = np.diff(quantized, axis=0, prepend=0).astype("<i2")
    header = json.dumps({"fps": 30, "frames": 6, "vertices": 3, "step_px": 0.125}).encode()
    data = b"ITPS" + struct.pack("<I", len(header)) + header + zlib.compress(deltas.tobytes())
    stream = read_params(data)
    assert stream.poses is None and "pose" not in stream.header
    assert np.abs(stream.offsets_px - offsets).max() <= OFFSET_TOLERANCE
    assert read_params(encode_params(offsets, 30)).poses is None  # still written so without poses
    header_again, decoded = decode_params(data)
    assert header_again["fps"] == 30
    np.testing.assert_array_equal(decoded, stream.offsets_px)


def test_a_bad_stream_is_a_clear_error():
    with pytest.raises(TimelineFileError, match="no ITPS magic"):
        read_params(b"RIFF\x00\x00\x00\x00")
    offsets, poses = random_stream(frames=4)
    data = encode_params(offsets, 25, poses)
    for broken in (data[:6], data[:-5], data[:12]):
        with pytest.raises(TimelineFileError, match="cut short or damaged"):
            read_params(broken)
    with pytest.raises(TimelineFileError, match="no ITPS magic"):
        decode_params(b"")


@pytest.mark.parametrize("motion", [["--head", "2"], ["--pose", "8,2,0"]])
def test_cli_stream_poses_are_the_timeline_head_curve(tmp_path, astronaut_png, motion):
    timeline_path, params_path, json_path = tmp_path / "t.json", tmp_path / "p.bin", tmp_path / "p.json"
    common = ["say", str(astronaut_png), "你好嗎", "--size", "160", "--fps", "12", "--seed", "3", *motion, "--quiet"]
    assert main([*common, "-o", str(tmp_path / "a.mp4"), "--timeline", str(timeline_path),
                 "--params", str(params_path)]) == 0
    timeline = load_timeline(timeline_path)
    stream = read_params(params_path.read_bytes())
    fps = stream.header["fps"]
    expected = np.array([head_pose(timeline.head, index / fps) for index in range(stream.header["frames"])])
    assert stream.poses.shape == (stream.offsets_px.shape[0], 5)
    assert (np.abs(stream.poses - expected) <= POSE_TOLERANCE).all()
    if motion[0] == "--pose":
        assert np.allclose(stream.poses[:, :3], [8.0, 2.0, 0.0])
    else:
        assert np.ptp(stream.poses[:, 0]) > 0.1  # the head really turns, so the frames are told apart
    # The JSON form of the same run carries the same poses, as integers of its steps.
    assert main([*common, "-o", str(tmp_path / "b.mp4"), "--params", str(json_path)]) == 0
    raw = json.loads(json_path.read_text())
    np.testing.assert_allclose(np.array(raw["head"]) * raw["pose_step"], stream.poses, atol=1e-9)
