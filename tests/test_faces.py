"""Small faces in big photos and group photos, through the real command line: ``imagetalk faces``, ``--face N``.

The test photos are made from real faces that ship in packages (scikit-image's astronaut, matplotlib's
Grace Hopper), shrunk and pasted into big grey canvases with a little noise, so where each face is is known.
"""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from imagetalk.cli import main
from imagetalk.face import search
from imagetalk.face.landmarks import find_faces
from imagetalk.types import FaceLandmarks


def run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture(scope="module")
def grace_hopper() -> np.ndarray:
    cbook = pytest.importorskip("matplotlib.cbook")
    with cbook.get_sample_data("grace_hopper.jpg") as handle:
        data = np.frombuffer(handle.read(), np.uint8)
    return cv2.cvtColor(cv2.imdecode(data, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _canvas(width: int, height: int, seed: int = 0) -> np.ndarray:
    """Grey with blotchy noise (made small and blown up: a 21-megapixel canvas in a few milliseconds)."""
    rng = np.random.default_rng(seed)
    small = rng.normal(128, 14, (height // 16 + 1, width // 16 + 1, 3)).clip(0, 255).astype(np.uint8)
    return np.ascontiguousarray(cv2.resize(small, (width, height), interpolation=cv2.INTER_LINEAR))


def _paste(canvas: np.ndarray, photo: np.ndarray, face_px: float, face_at: tuple[int, int]) -> np.ndarray:
    """Paste ``photo`` shrunk so its face box is ``face_px`` wide, with that box's corner at ``face_at``.

    Returns the box ``(x, y, w, h)`` the face was pasted to.
    """
    x, y, w, h = find_faces(photo)[0].box_px
    # The head and shoulders: the face box with most of a box's width of margin all round.
    x0, y0 = max(0, int(x - 0.9 * w)), max(0, int(y - 0.9 * h))
    photo = photo[y0:int(y + 1.9 * h), x0:int(x + 1.9 * w)]
    x, y = x - x0, y - y0
    k = face_px / w
    small = cv2.resize(photo, (round(photo.shape[1] * k), round(photo.shape[0] * k)), interpolation=cv2.INTER_AREA)
    left, top = face_at[0] - round(x * k), face_at[1] - round(y * k)
    canvas[top:top + small.shape[0], left:left + small.shape[1]] = small
    return np.array([left + x * k, top + y * k, w * k, h * k])


def _write(path, image: np.ndarray):
    assert cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    return path


@pytest.fixture(scope="module")
def wide_photo(tmp_path_factory, astronaut):
    """7,000 x 3,000 with the astronaut's face 160 px wide on the right (the issue's case, smaller)."""
    canvas = _canvas(7000, 3000)
    truth = _paste(canvas, astronaut, 160, (5600, 1300))
    return _write(tmp_path_factory.mktemp("faces") / "wide.png", canvas), truth


@pytest.fixture(scope="module")
def group_photo(tmp_path_factory, astronaut, grace_hopper):
    """1,200 x 800 with two faces: the astronaut 150 px wide on the right, Grace Hopper 100 px on the left."""
    canvas = _canvas(1200, 800, seed=1)
    big = _paste(canvas, astronaut, 150, (800, 200))
    small = _paste(canvas, grace_hopper, 100, (150, 300))
    return _write(tmp_path_factory.mktemp("faces") / "group.png", canvas), (big, small)


def _near(box, truth, within: float = 0.12) -> bool:
    """Whether a found box is the pasted one: centres within ``within`` of its width, sizes within twice that.

    The detector's box for one face varies by some 10 % with the face's size and surroundings.
    """
    box, truth = np.asarray(box, float), np.asarray(truth, float)
    centre = np.abs(box[:2] + box[2:] / 2 - truth[:2] - truth[2:] / 2).max()
    return bool(centre < within * truth[2] and np.abs(box[2:] / truth[2:] - 1).max() < 2 * within)


def _faces_json(path, capsys) -> list[dict]:
    code, out, err = run(["faces", str(path), "--json"], capsys)
    assert code == 0, err
    return json.loads(out)


def test_the_small_face_in_a_wide_photo_is_found_where_it_was_pasted(wide_photo, capsys):
    path, truth = wide_photo
    (face,) = _faces_json(path, capsys)
    assert face["index"] == 0 and 0.5 <= face["score"] <= 1.0
    # In the file's own pixels, though the photo is searched in a 4,096 px copy.
    assert _near(face["box"], truth, 0.06), (face["box"], truth)


def test_group_photo_faces_are_numbered_largest_first_the_same_every_run(group_photo, capsys):
    path, (big, small) = group_photo
    faces = _faces_json(path, capsys)
    assert [f["index"] for f in faces] == [0, 1]
    for face, truth in zip(faces, (big, small), strict=True):
        assert _near(face["box"], truth), (face["box"], truth)
    assert _faces_json(path, capsys) == faces
    code, out, _ = run(["faces", str(path)], capsys)
    assert code == 0
    lines = out.splitlines()
    assert lines[0].split()[:2] == ["face", "x"] and [line.split()[0] for line in lines[1:]] == ["0", "1"]


def test_say_face_1_animates_the_second_face_only(group_photo, tmp_path, capsys):
    av = pytest.importorskip("av")
    path, (big, small) = group_photo
    out = tmp_path / "second.mp4"
    code, _, err = run(["say", str(path), "你好", "--face", "1", "--frame", "full", "--voice", "espeak", "--size",
                        "480", "--quiet", "-o", str(out)], capsys)
    assert code == 0, err
    with av.open(str(out)) as container:
        frames = np.stack([f.to_ndarray(format="rgb24").astype(np.float32) for f in container.decode(video=0)])
    scale = frames.shape[2] / 1200
    motion = np.abs(frames - frames[0]).max(axis=3).max(axis=0)

    def moved(box):
        x, y, w, h = (np.asarray(box) * scale).round().astype(int)
        return float(motion[y:y + h, x:x + w].mean())

    assert moved(small) > 4.0, moved(small)
    assert moved(big) < 0.25 * moved(small), (moved(big), moved(small))


def test_preview_draws_numbered_boxes(group_photo, tmp_path, capsys):
    path, _ = group_photo
    first = _faces_json(path, capsys)[0]["box"]
    preview = tmp_path / "faces.png"
    code, _, err = run(["faces", str(path), "--preview", str(preview)], capsys)
    assert code == 0, err
    drawn, original = cv2.imread(str(preview)), cv2.imread(str(path))
    assert drawn.shape == original.shape
    x, y, w, _h = first
    edge = drawn[y - 2:y + 3, x + w // 4:x + 3 * w // 4].reshape(-1, 3)
    # The box's yellow (BGR) on the top edge of the first face.
    assert ((edge[:, 0] < 80) & (edge[:, 1] > 180) & (edge[:, 2] > 200)).mean() > 0.3


def test_no_face_is_exit_4_and_no_preview(tmp_path, capsys):
    blank = _write(tmp_path / "blank.png", _canvas(900, 600))
    preview = tmp_path / "none.png"
    code, out, err = run(["faces", str(blank), "--preview", str(preview), "--json"], capsys)
    assert code == 4 and out == ""
    assert err.count("\n") == 1 and "no face found" in err and "Traceback" not in err
    assert not preview.exists() and list(tmp_path.iterdir()) == [blank]


def test_bad_image_is_exit_3(tmp_path, capsys):
    bad = tmp_path / "bad.png"
    bad.write_text("not a picture")
    code, _, err = run(["faces", str(bad)], capsys)
    assert code == 3 and err.count("\n") == 1


def test_face_beyond_the_list_says_how_to_see_the_numbers(group_photo, tmp_path, capsys):
    path, _ = group_photo
    code, _, err = run(["fit", str(path), "--face", "2", "-o", str(tmp_path / "m.json")], capsys)
    assert code == 2 and "imagetalk faces" in err
    assert not (tmp_path / "m.json").exists()


def test_an_80_px_face_in_a_10000_px_photo(astronaut):
    canvas = _canvas(10000, 4000, seed=2)
    truth = _paste(canvas, astronaut, 84, (2500, 3000))
    (face,) = search.list_faces(canvas)
    assert _near(face.box_px, truth), (face.box_px, truth)


def test_a_grey_small_face_in_a_10000_px_photo(astronaut):
    canvas = _canvas(10000, 4000, seed=3)
    truth = _paste(canvas, astronaut, 120, (2500, 2200))
    grey = cv2.cvtColor(canvas, cv2.COLOR_RGB2GRAY)
    (face,) = search.list_faces(grey)
    assert _near(face.box_px, truth), (face.box_px, truth)


def test_tiles_in_a_batch_give_what_one_at_a_time_gives(astronaut):
    from imagetalk.face.landmarks import get_models

    models = get_models()
    small = cv2.resize(astronaut, (192, 192), interpolation=cv2.INTER_AREA)
    tiles = [small, np.full((192, 192, 3), 128, np.uint8), small[::-1].copy(), astronaut[:300, 100:400]]
    batch = models.detect_many(tiles, full_range=True)
    assert [len(dets) for dets in batch] == [len(models.detect(t, full_range=True)) for t in tiles]
    assert batch[0] and not batch[1]
    for dets, tile in zip(batch, tiles, strict=True):
        for got, want in zip(dets, models.detect(tile, full_range=True), strict=True):
            np.testing.assert_allclose(got.box_px, want.box_px, atol=1e-4)


def test_an_ordinary_photo_never_searches_tiles(astronaut, monkeypatch):
    def refuse(*_args):
        raise AssertionError("the tile pass ran on an ordinary photo")

    monkeypatch.setattr(search, "_tile_pass", refuse)
    assert len(search.list_faces(astronaut)) == 1


def test_order_is_largest_first_then_left_to_right():
    def face(x, y, w):
        return FaceLandmarks(points_px=np.zeros((468, 2)), score=1.0, box_px=(x, y, w, w))

    faces = [face(500, 0, 100), face(100, 50, 100), face(300, 0, 120), face(100, 10, 100)]
    ordered = search.order_faces(faces)
    assert [f.box_px[:2] for f in ordered] == [(300, 0), (100, 10), (100, 50), (500, 0)]


def test_the_web_app_lists_the_faces_and_refits_the_one_clicked(client, group_photo):
    path, (big, small) = group_photo
    answer = client.post("/api/face", files={"file": ("group.png", path.read_bytes(), "image/png")})
    assert answer.status_code == 200, answer.text
    body = answer.json()
    assert [f["index"] for f in body["faces"]] == [0, 1]
    assert _near(body["faces"][1]["box"], small) and _near(body["faces"][0]["box"], big)
    sid = body["session"]

    def centre(mask):
        vertices = np.asarray(mask["vertices"])
        return vertices.mean(axis=0)

    assert np.abs(centre(body["mask"]) - (big[:2] + big[2:] / 2)).max() < big[2]
    chosen = client.post(f"/api/s/{sid}/face", json={"index": 1})
    assert chosen.status_code == 200, chosen.text
    assert chosen.json()["face"] == 1 and chosen.json()["undo"] == 1
    assert np.abs(centre(chosen.json()) - (small[:2] + small[2:] / 2)).max() < small[2]
    # Reset returns to the chosen face's fit; undo to the first face's.
    reset = client.post(f"/api/s/{sid}/mask/reset").json()
    assert np.allclose(reset["vertices"], chosen.json()["vertices"])
    assert client.post(f"/api/s/{sid}/face", json={"index": 2}).status_code == 400
    assert client.post(f"/api/s/{sid}/face", json={"index": -1}).status_code in (400, 422)


@pytest.mark.slow
def test_the_page_numbers_the_faces_and_a_click_refits(group_photo, serving, open_page):
    """In Chromium: the boxes are drawn over the picture with their numbers, and a click on one moves the mask."""
    from imagetalk.web.app import create_app

    path, (_big, small) = group_photo
    with serving(create_app()) as url, open_page(url) as page:
        page.set_input_files("#file", str(path))
        page.wait_for_selector(".face-choice >> nth=1", timeout=60000)
        assert page.locator(".face-choice").all_inner_texts() == ["0", "1"]
        page.click(".face-choice >> nth=1")
        page.wait_for_selector(".face-choice.chosen[data-index='1']", timeout=30000)
        box = page.evaluate("() => window.imagetalk.box")
    assert box is not None
    centre = np.array([box[0] + box[2] / 2, box[1] + box[3] / 2])
    assert np.abs(centre - (small[:2] + small[2:] / 2)).max() < small[2], (box, small)
