"""Dataset readers on tiny files written in the datasets' own layouts (KITTI, Middlebury, Scene Flow)."""
import cv2
import numpy as np

from export.data.kitti import kitti_pairs, read_kitti
from export.data.middlebury import depth_mm, middlebury_scenes, read_calib, read_middlebury
from export.data.sceneflow import read_sceneflow, sceneflow_pairs
from stereo_cli.io.files import write_kitti_png, write_pfm


def image(path, value, shape=(8, 12)):
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), np.full((*shape, 3), value, np.uint8))


def test_sceneflow_layout(tmp_path):
    seq = "TRAIN/A/0000"
    for side, value in (("left", 10), ("right", 20)):
        image(tmp_path / "frames_cleanpass" / seq / side / "0006.png", value)
    disparity = np.arange(96, dtype=np.float32).reshape(8, 12)
    (tmp_path / "disparity" / seq / "left").mkdir(parents=True)
    write_pfm(tmp_path / "disparity" / seq / "left" / "0006.pfm", disparity)
    image(tmp_path / "frames_cleanpass" / "TEST/A/0001/left/0000.png", 1)  # no GT: skipped
    triples = sceneflow_pairs(tmp_path, split="TRAIN")
    assert len(triples) == 1
    sample = read_sceneflow(*triples[0])
    assert sample.left[0, 0, 0] == 10 and sample.right[0, 0, 0] == 20
    assert np.array_equal(sample.disparity_px, disparity)


def write_kitti_frame(root, left_dir, right_dir, occ_dir, noc_dir, name):
    image(root / left_dir / name, 50)
    image(root / right_dir / name, 60)
    occ = np.full((8, 12), 12.5, np.float32)
    occ[0, 0] = np.nan
    noc = occ.copy()
    noc[:, :3] = np.nan
    for folder, values in ((occ_dir, occ), (noc_dir, noc)):
        (root / folder).mkdir(parents=True, exist_ok=True)
        write_kitti_png(root / folder / name, values)


def test_kitti_2015_and_2012_layouts(tmp_path):
    write_kitti_frame(tmp_path / "k15", "image_2", "image_3", "disp_occ_0", "disp_noc_0",
                      "000000_10.png")
    image(tmp_path / "k15" / "image_2" / "000000_11.png", 1)  # next frame: not stereo GT
    write_kitti_frame(tmp_path / "k12", "colored_0", "colored_1", "disp_occ", "disp_noc",
                      "000003_10.png")
    for root, benchmark in ((tmp_path / "k15", "2015"), (tmp_path / "k12", "2012")):
        rows = kitti_pairs(root, benchmark)
        assert len(rows) == 1
        sample = read_kitti(*rows[0])
        assert np.isnan(sample.disparity_px[0, 0])
        assert sample.disparity_px[4, 4] == 12.5
        assert not sample.non_occluded[:, :3].any() and sample.non_occluded[1:, 3:].all()


def test_middlebury_scene_and_calib(tmp_path):
    scene = tmp_path / "Motorcycle-perfect"
    image(scene / "im0.png", 30)
    image(scene / "im1.png", 40)
    truth = np.full((8, 12), 40.0, np.float32)
    truth[2, 2] = np.inf
    write_pfm(scene / "disp0GT.pfm", truth)
    mask = np.full((8, 12), 255, np.uint8)
    mask[:, 0] = 128
    cv2.imwrite(str(scene / "mask0nocc.png"), mask)
    (scene / "calib.txt").write_text(
        "cam0=[3979.911 0 1244.772; 0 3979.911 1019.507; 0 0 1]\n"
        "cam1=[3979.911 0 1369.115; 0 3979.911 1019.507; 0 0 1]\n"
        "doffs=124.343\nbaseline=193.001\nwidth=2964\nheight=1988\nndisp=270\n"
        "isint=0\nvmin=23\nvmax=245\ndyavg=0\ndymax=0\n")
    assert middlebury_scenes(tmp_path) == [scene]
    sample = read_middlebury(scene)
    assert np.isnan(sample.disparity_px[2, 2]) and sample.disparity_px[0, 0] == 40
    assert not sample.non_occluded[:, 0].any() and sample.non_occluded[:, 1:].all()
    calib = read_calib(scene / "calib.txt")
    assert calib["cam0"].shape == (3, 3) and calib["ndisp"] == 270
    assert calib["doffs"] == 124.343
    # depth = baseline * f / (d + doffs)
    assert np.isclose(depth_mm(np.float32(100.0), calib), 193.001 * 3979.911 / 224.343)


def test_sceneflow_disparity_is_positive_and_points_left_to_right(tmp_path):
    """Scene Flow's convention, kept by the reader: the left pixel x shows what the right
    view shows at x - d, with d > 0 (not flipped, not the right view's map)."""
    import cv2

    rng = np.random.default_rng(0)
    left = rng.integers(0, 255, (8, 40, 3), dtype=np.uint8)
    shift = 5
    right = np.roll(left, -shift, axis=1)  # right(x) = left(x + 5): left(x) = right(x - 5)
    seq = "TRAIN/A/0001"
    for side, view in (("left", left), ("right", right)):
        (tmp_path / "frames_finalpass" / seq / side).mkdir(parents=True)
        cv2.imwrite(str(tmp_path / "frames_finalpass" / seq / side / "0000.png"), view)
    (tmp_path / "disparity" / seq / "left").mkdir(parents=True)
    write_pfm(tmp_path / "disparity" / seq / "left" / "0000.pfm",
              np.full((8, 40), float(shift), np.float32))
    triple = sceneflow_pairs(tmp_path, "frames_finalpass", split="TRAIN")[0]
    sample = read_sceneflow(*triple)
    d = sample.disparity_px.astype(int)
    assert (d == shift).all()
    columns = np.arange(shift, 40)
    np.testing.assert_array_equal(sample.left[:, columns], sample.right[:, columns - d[0, 5]])
    write_pfm(triple[2], np.full((8, 40), -float(shift), np.float32))  # a negated release
    assert (read_sceneflow(*triple).disparity_px == shift).all()
