"""bench.board_pairs: OpenCV's stereo-calibration list read in its order, the views calibrated
and rectified by our own code so that a match lies on its row, and the pairs written where
bench.accuracy's board_pairs() finds them."""
import numpy as np
import pytest

from bench.accuracy import folder_pairs
from bench.board_pairs import BOARD, listed_views, rectified_pairs, write_pairs
from stereo_cli.cameras.boards import BoardFinder
from tests.board_scenes import stereo_views

LIST_XML = """<?xml version="1.0"?>
<opencv_storage>
<imagelist>
{}
</imagelist>
</opencv_storage>
"""


def test_the_list_is_read_as_pairs_in_its_order(tmp_path):
    names = ["left03.jpg", "right03.jpg", "left01.jpg", "right01.jpg"]
    (tmp_path / "stereo_calib.xml").write_text(
        LIST_XML.format("\n".join(f'"{n}"' for n in names)))
    assert listed_views(tmp_path) == [("03", tmp_path / "left03.jpg", tmp_path / "right03.jpg"),
                                      ("01", tmp_path / "left01.jpg", tmp_path / "right01.jpg")]
    (tmp_path / "stereo_calib.xml").write_text(LIST_XML.format('"left01.jpg"'))
    with pytest.raises(SystemExit, match="no list of left, right pairs"):
        listed_views(tmp_path)


@pytest.fixture(scope="module")
def rectified():
    views = [(f"{i:02d}", left, right) for i, (left, right) in enumerate(stereo_views(10))]
    return views, *rectified_pairs(views)


def test_rectified_a_corner_lies_on_its_row_in_both_views(rectified):
    views, pairs, report = rectified
    assert [name for name, _, _ in pairs] == [name for name, _, _ in views]
    finder = BoardFinder(BOARD)
    rows, columns = [], []
    for _, left, right in pairs:
        assert left.dtype == right.dtype == np.uint8 and left.shape == views[0][1].shape
        found = [finder.find(view) for view in (left, right)]
        if all(f is not None for f in found):
            rows.append(found[0].corners_px[:, 1] - found[1].corners_px[:, 1])
            columns.append(found[0].corners_px[:, 0] - found[1].corners_px[:, 0])
    assert len(rows) >= 8  # the board stays in view once rectified
    # the raw views' rows differ by pixels (the rig is rotated and distorted); rectified,
    # a corner's rows agree to a fraction of a pixel, and it lies to the left in the right view
    assert np.abs(np.concatenate(rows)).mean() < 0.3
    assert (np.concatenate(columns) > 0).all()
    assert report.rms_px < 0.3


def test_the_written_pairs_are_the_ones_the_bench_reads(rectified, tmp_path):
    _, pairs, _ = rectified
    write_pairs(pairs[:3], tmp_path / "boards")
    read = folder_pairs(tmp_path / "boards")
    assert len(read) == 3
    for (_, left, right), (left_rgb, right_rgb) in zip(pairs[:3], read):
        assert np.array_equal(left_rgb[..., 1], left) and np.array_equal(right_rgb[..., 0], right)
    assert folder_pairs(tmp_path / "none") == ()


def test_the_raw_views_rows_differ_before_rectifying():
    """The check above can fail: the same corners in the raw views are rows apart."""
    left, right = stereo_views(1)[0]
    finder = BoardFinder(BOARD)
    found = [finder.find(view) for view in (left, right)]
    assert np.abs(found[0].corners_px[:, 1] - found[1].corners_px[:, 1]).mean() > 1.0
