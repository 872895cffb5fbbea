"""Frames holding both views: split by hand, and `--sbs` / `--top-bottom` writing exactly what
the two-image command writes, for one frame and for a folder of them."""
import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from stereo_cli.cameras import Camera, split_frame
from stereo_cli.cli import main
from stereo_cli.errors import InputError
from stereo_cli.runs.pairs import find_frames
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_split_by_hand():
    frame = np.arange(2 * 4).reshape(2, 4)
    left, right = split_frame(frame, "sbs")
    assert left.tolist() == [[0, 1], [4, 5]] and right.tolist() == [[2, 3], [6, 7]]
    top, bottom = split_frame(frame, "top-bottom")
    assert top.tolist() == [[0, 1, 2, 3]] and bottom.tolist() == [[4, 5, 6, 7]]
    assert left.flags.c_contiguous and right.flags.c_contiguous


@pytest.mark.parametrize("layout, shape, message", [
    ("sbs", (4, 5, 3), "a side-by-side frame has an even width, this one is 5 px"),
    ("top-bottom", (3, 4, 3), "a top-bottom frame has an even height, this one is 3 px")])
def test_odd_frames_are_refused(layout, shape, message):
    with pytest.raises(InputError, match=message):
        split_frame(np.zeros(shape), layout, "f.png")


def test_a_camera_takes_one_frame_or_two_views():
    frame = np.zeros((2, 4, 3), np.float32)
    with pytest.raises(InputError, match="--sbs takes one frame"):
        Camera("sbs").views(frame, frame)
    with pytest.raises(InputError, match="give the right view too"):
        Camera().views(frame)
    left, right = Camera("sbs").views(frame)
    assert left.shape == right.shape == (2, 2, 3)


@pytest.mark.parametrize("layout, join", [("sbs", cv2.hconcat), ("top-bottom", cv2.vconcat)])
def test_a_frame_writes_exactly_the_bytes_of_its_two_views(tmp_path, layout, join):
    frame = join([cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))])
    cv2.imwrite(str(tmp_path / "frame.png"), frame)
    assert run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "two.png", "-q"]).exit_code == 0
    result = run([tmp_path / "frame.png", f"--{layout}", "-o", tmp_path / "one.png", "-q"])
    assert result.exit_code == 0, result.output
    for name in ("", "_color"):
        assert (tmp_path / f"one{name}.png").read_bytes() == \
            (tmp_path / f"two{name}.png").read_bytes()


def test_an_odd_frame_on_the_command_is_one_line(tmp_path):
    frame = cv2.hconcat([cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))])
    cv2.imwrite(str(tmp_path / "odd.png"), frame[:, 1:])
    result = run([tmp_path / "odd.png", "--sbs", "-o", tmp_path / "d.png"])
    assert result.exit_code == 1 and result.output.splitlines() == [
        f"Error: {tmp_path / 'odd.png'}: a side-by-side frame has an even width, this one is "
        f"{frame.shape[1] - 1} px"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.png"]


def test_batch_takes_every_image_as_a_frame(tmp_path):
    frame = cv2.hconcat([cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))])
    (tmp_path / "in" / "day").mkdir(parents=True)
    cv2.imwrite(str(tmp_path / "in" / "day" / "f1.png"), frame)
    cv2.imwrite(str(tmp_path / "in" / "f2.png"), frame)
    cv2.imwrite(str(tmp_path / "in" / "f2.jpg"), frame)
    assert [p.key for p in find_frames(tmp_path / "in")] == ["day/f1", "f2", "f2.png"]
    result = run(["batch", tmp_path / "in", "--sbs", "-o", tmp_path / "out", "-q"])
    assert result.exit_code == 0, result.output
    assert "3 pairs: 3 written" in result.output
    assert run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "two.png", "-q"]).exit_code == 0
    assert (tmp_path / "out/day/f1.png").read_bytes() == (tmp_path / "two.png").read_bytes()
    (tmp_path / "empty").mkdir()
    empty = run(["batch", tmp_path / "empty", "--sbs", "-o", tmp_path / "x", "-q"])
    assert empty.exit_code == 1 and "no images found" in empty.output


def test_the_api_takes_a_frame_with_its_layout():
    from stereo_cli import predict
    left, right = cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))
    frame = cv2.vconcat([left, right])[:, :, ::-1]  # RGB, as the API takes arrays
    two = predict(left[:, :, ::-1], right[:, :, ::-1], method="sgbm")
    assert np.array_equal(predict(frame, layout="top-bottom", method="sgbm"), two)
    with pytest.raises(InputError, match="give the right view too"):
        predict(frame, method="sgbm")
