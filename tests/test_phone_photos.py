"""Phone photos (HEIC, AVIF) and EXIF orientation, through ``load_image`` and the real command line.

Every picture is made here from ``skimage.data.astronaut``, cropped to 400x512 (so a quarter turn changes
its size) with a red square in its top-left corner (so a mirror or a half turn shows). For each of the
eight EXIF orientations the pixels are stored transformed so that applying the orientation gives the
upright picture back; reading must give that upright picture every time.
"""

from __future__ import annotations

import json
import subprocess
import sys

import av
import numpy as np
import pytest

from imagetalk.cli import main
from imagetalk.media.image import load_image
from imagetalk.media.phone import phone_format

Image = pytest.importorskip("PIL.Image")
pillow_heif = pytest.importorskip("pillow_heif")
pillow_heif.register_heif_opener()

BOX = ["--box", "100,90,200,260"]  # the astronaut's face in the 400-wide crop: no face finding needed
MARK = 40  # the red square's side, in pixels

# What each EXIF orientation asks the viewer to do, undone: the stored pixels for an upright picture `u`.
STORED = {
    1: lambda u: u,
    2: lambda u: u[:, ::-1],  # mirrored left to right
    3: lambda u: u[::-1, ::-1],  # turned half way
    4: lambda u: u[::-1],  # mirrored top to bottom
    5: lambda u: u.transpose(1, 0, 2),  # mirrored about the main diagonal
    6: lambda u: np.rot90(u, 1),  # "turn 90 degrees clockwise to view": stored a quarter turn anticlockwise
    7: lambda u: u[::-1, ::-1].transpose(1, 0, 2),  # mirrored about the other diagonal
    8: lambda u: np.rot90(u, -1),  # "turn 90 degrees anticlockwise to view"
}


@pytest.fixture(scope="module")
def upright(astronaut) -> np.ndarray:
    picture = np.ascontiguousarray(astronaut[:, 50:450])
    picture[:MARK, :MARK] = (255, 0, 0)
    return picture


def _save(path, upright: np.ndarray, orientation: int = 1, **options) -> None:
    exif = Image.Exif()
    exif[0x0112] = orientation
    stored = np.ascontiguousarray(STORED[orientation](upright))
    # pillow-heif turns the EXIF orientation into HEIF's irot/imir boxes when given the EXIF as bytes.
    Image.fromarray(stored).save(path, exif=exif.tobytes(), quality=options.pop("quality", 92), **options)


def _assert_upright(image: np.ndarray, upright: np.ndarray) -> None:
    assert image.shape == upright.shape
    difference = np.abs(image.astype(np.int16) - upright.astype(np.int16))
    assert difference.mean() < 5, difference.mean()  # lossy coding; any wrong turn or mirror gives > 30
    corner = image[4:MARK - 4, 4:MARK - 4].reshape(-1, 3).mean(axis=0)
    assert corner[0] > 200 and corner[1:].max() < 60, corner


# ---------------------------------------------------------------- telling the format by its header


@pytest.mark.parametrize(("head", "kind"), [
    (b"\0\0\0\x18ftypheic\0\0\0\0mif1heic", "HEIC"),
    (b"\0\0\0\x18ftypheix\0\0\0\0mif1heix", "HEIC"),
    (b"\0\0\0\x18ftypmif1\0\0\0\0mif1heic", "HEIC"),
    (b"\0\0\0\x14ftypmsf1\0\0\0\0msf1", "HEIC"),
    (b"\0\0\0\x1cftypavif\0\0\0\0avifmif1miaf", "AVIF"),
    (b"\0\0\0\x18ftypavis\0\0\0\0avismsf1", "AVIF"),
    (b"\0\0\0\x18ftypisom\0\0\0\0isomavc1", None),  # MP4
    (b"\0\0\0\x14ftypqt  \0\0\0\0qt  ", None),  # MOV
    (b"\xff\xd8\xff\xe0\0\x10JFIF\0", None),
    (b"ftyp", None),
])
def test_format_is_told_by_the_ftyp_box(head, kind):
    assert phone_format(head) == kind


def test_the_writers_used_here_give_the_expected_brands(tmp_path, upright):
    for suffix, kind in ((".heic", "HEIC"), (".avif", "AVIF")):
        path = tmp_path / f"x{suffix}"
        _save(path, upright)
        assert phone_format(path.read_bytes()) == kind


def test_a_heic_named_jpg_still_opens(tmp_path, upright):
    path = tmp_path / "from_a_messenger.jpg"
    _save(path, upright, format="HEIF")
    assert phone_format(path.read_bytes()) == "HEIC"
    _assert_upright(load_image(path), upright)


# ---------------------------------------------------------------- all eight orientations


@pytest.mark.parametrize("suffix", [".jpg", ".heic", ".avif"])
@pytest.mark.parametrize("orientation", range(1, 9))
def test_every_orientation_reads_upright(tmp_path, upright, orientation, suffix):
    path = tmp_path / f"turned{orientation}{suffix}"
    _save(path, upright, orientation)
    _assert_upright(load_image(path), upright)


@pytest.mark.parametrize(("suffix", "orientation"), [(".jpg", n) for n in range(1, 9)] + [(".heic", 6), (".avif", 7)])
def test_every_orientation_upright_through_the_cli(tmp_path, upright, capsys, orientation, suffix):
    picture = tmp_path / f"turned{orientation}{suffix}"
    _save(picture, upright, orientation)
    mask, preview = tmp_path / "m.json", tmp_path / "p.png"
    code = main(["fit", str(picture), *BOX, "-o", str(mask), "--preview", str(preview)])
    assert code == 0, capsys.readouterr().err
    assert json.loads(mask.read_text())["image_size"] == [400, 512]
    drawn = load_image(preview)  # the mesh over the picture, drawn at twice its size
    assert drawn.shape == (1024, 800, 3)
    half = drawn.reshape(512, 2, 400, 2, 3).mean(axis=(1, 3)).astype(np.uint8)
    # The mesh covers the face; the corners are the picture's own pixels.
    for rows, columns in ((slice(0, 64), slice(0, 64)), (slice(0, 64), slice(336, 400)),
                          (slice(448, 512), slice(0, 64)), (slice(448, 512), slice(336, 400))):
        difference = np.abs(half[rows, columns].astype(np.int16) - upright[rows, columns].astype(np.int16))
        assert difference.mean() < 8, (rows, columns, difference.mean())


# ---------------------------------------------------------------- a phone photo made into a video


def _frames(path) -> list[np.ndarray]:
    with av.open(str(path)) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


@pytest.mark.parametrize("suffix", [".heic", ".avif"])
def test_say_from_a_phone_photo(tmp_path, upright, capsys, suffix):
    picture, out = tmp_path / f"photo{suffix}", tmp_path / "out.mp4"
    _save(picture, upright, 6)
    code = main(["say", str(picture), "你好", "--voice", "espeak", "--size", "128", "--quiet", "-o", str(out)])
    assert code == 0, capsys.readouterr().err
    frames = _frames(out)
    assert len(frames) > 10
    height, width = frames[0].shape[:2]
    assert max(height, width) == 128 and height > width  # the upright picture, taller than wide
    # The red corner survives into the video: the picture was not turned or mirrored on its way.
    corner = frames[0][1:height * MARK // 512 - 1, 1:width * MARK // 400 - 1].reshape(-1, 3).mean(axis=0)
    assert corner[0] > 150 and corner[1:].max() < 90, corner
    assert np.std(np.stack(frames).astype(np.float32), axis=0).max() > 10  # something moves


# ---------------------------------------------------------------- damaged files, and no decoder


def _one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("imagetalk: ") and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize("suffix", [".heic", ".avif"])
def test_a_damaged_phone_photo_is_one_line_exit_3(tmp_path, upright, capsys, suffix):
    whole = tmp_path / f"whole{suffix}"
    _save(whole, upright)
    data = whole.read_bytes()
    for name, damaged in (("cut", data[:len(data) // 3]),
                          ("garbled", data[:64] + bytes(len(data) - 64)),
                          ("header only", data[:32])):
        picture = tmp_path / f"{name}{suffix}"
        picture.write_bytes(damaged)
        code = main(["fit", str(picture), "-o", str(tmp_path / "m.json")])
        line = _one_line(capsys.readouterr().err)
        assert code == 3, line
        assert "damaged" in line and picture.name in line and ("HEIC" in line or "AVIF" in line), line
        assert not (tmp_path / "m.json").exists()


@pytest.mark.parametrize(("suffix", "hidden", "kind"), [(".heic", "pillow_heif", "HEIC"), (".heic", "PIL", "HEIC"),
                                                         (".avif", "PIL", "AVIF")])
def test_without_the_extra_the_message_names_it(tmp_path, upright, capsys, monkeypatch, suffix, hidden, kind):
    picture = tmp_path / f"photo{suffix}"
    _save(picture, upright)
    monkeypatch.setitem(sys.modules, hidden, None)  # "import pillow_heif" now raises ImportError
    code = main(["fit", str(picture), "-o", str(tmp_path / "m.json")])
    line = _one_line(capsys.readouterr().err)
    assert code == 3
    article = "an" if kind == "AVIF" else "a"
    assert line == (f"imagetalk: {str(picture)!r} is {article} {kind} image; install the phone-photo extra: "
                    "pip install 'imagetalk[heic]'")


def test_without_pillows_avif_decoder_the_message_names_the_extra(tmp_path, upright, capsys, monkeypatch):
    from PIL import features

    picture = tmp_path / "photo.avif"
    _save(picture, upright)
    monkeypatch.setattr(features, "check", lambda name: name != "avif")  # a Pillow built without libavif
    code = main(["fit", str(picture), "-o", str(tmp_path / "m.json")])
    assert code == 3 and "imagetalk[heic]" in _one_line(capsys.readouterr().err)


def test_without_the_extra_in_a_fresh_process(tmp_path, upright):
    picture = tmp_path / "photo.heic"
    _save(picture, upright)
    script = ("import sys; sys.modules['pillow_heif'] = None; from imagetalk.cli import main; "
              f"sys.exit(main(['fit', {str(picture)!r}, '-o', {str(tmp_path / 'm.json')!r}]))")
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert done.returncode == 3, done.stderr
    assert _one_line(done.stderr).endswith("install the phone-photo extra: pip install 'imagetalk[heic]'")
