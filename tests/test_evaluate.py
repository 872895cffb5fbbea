import json
import zipfile

import cv2
import numpy as np
from click.testing import CliRunner

from stereo_cli.cli import main
from stereo_cli.colormap import error_image
from stereo_cli.commands.eval_command import table
from stereo_cli.io.files import read_kitti_png, write_kitti_png, write_pfm
from stereo_cli.metrics import filled_estimate


def invoke(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def kitti2015_tree(root):
    """Two frames; frame 0 has 1 bg outlier of 4 noc pixels, frame 1 none of 4 (one fg)."""
    for folder in ("disp_occ_0", "disp_noc_0", "obj_map"):
        (root / "gt" / folder).mkdir(parents=True)
    (root / "pred" / "disp_0").mkdir(parents=True)
    truth = np.array([[10.0, 10.0], [10.0, 10.0]])
    occ = np.array([[10.0, 10.0], [10.0, 40.0]])
    for i, estimate in enumerate((np.array([[10.0, 20.0], [10.0, 10.0]]),
                                  np.array([[10.0, 10.0], [10.0, 10.0]]))):
        name = f"00000{i}_10.png"
        write_kitti_png(root / "gt" / "disp_noc_0" / name, truth)
        write_kitti_png(root / "gt" / "disp_occ_0" / name, occ)
        cv2.imwrite(str(root / "gt" / "obj_map" / name), np.array([[0, 0], [0, i]], np.uint8))
        write_kitti_png(root / "pred" / "disp_0" / name, estimate)
    return root / "pred", root / "gt"


def test_kitti2015_eval_table_json_and_error_images(tmp_path):
    pred, gt = kitti2015_tree(tmp_path)
    result = invoke(["eval", pred, gt, "--benchmark", "2015", "--json", "--errors",
                     tmp_path / "errors"])
    assert result.exit_code == 0, result.output
    scores = json.loads(result.output)
    assert scores["images"] == 2
    assert scores["noc"]["D1-all"] == 100 / 8  # counts summed over both images
    assert scores["noc"]["D1-bg"] == 100 / 7 and scores["noc"]["D1-fg"] == 0.0
    # all-pixels GT adds the occluded pixel at 40 px where both estimates say 10
    assert scores["all"]["D1-all"] == 300 / 8
    assert sorted(p.name for p in (tmp_path / "errors").iterdir()) == ["000000_10.png",
                                                                       "000001_10.png"]
    assert scores["benchmark"] == "2015"
    assert result.output == json.dumps(scores, indent=2) + "\n"  # two-space indented
    printed = invoke(["eval", pred, gt, "--benchmark", "2015"])
    assert printed.output == f"2015: 2 image(s)\n{table(scores)}\n"


def test_the_table_has_a_row_per_region_and_a_column_per_metric():
    kitti = {"noc": {"D1-bg": 12.5, "D1-all": 1 / 3}, "all": {"D1-bg": 37.5, "D1-all": 2.0},
             "images": 2}
    assert table(kitti) == ("region       D1-bg      D1-all\n"
                            "noc         12.500       0.333\n"
                            "all         37.500       2.000")
    sceneflow = {"all": {"epe": 10 / 6, "bad1": 0.0}, "images": 1}  # one region only
    assert table(sceneflow) == ("region         epe        bad1\n"
                                "all          1.667       0.000")


def test_missing_prediction_is_an_error(tmp_path):
    pred, gt = kitti2015_tree(tmp_path)
    (pred / "disp_0" / "000001_10.png").unlink()
    result = invoke(["eval", pred, gt, "--benchmark", "2015"])
    assert result.exit_code == 1 and "1 of 2 predictions missing" in result.output


def test_middlebury_and_sceneflow_files(tmp_path):
    truth = np.array([[10.0, 10.0, 10.0, np.inf]], np.float32)
    write_pfm(tmp_path / "disp0GT.pfm", truth)
    write_pfm(tmp_path / "pred.pfm", np.array([[10.0, 11.5, 13.0, 0.0]], np.float32))
    result = invoke(["eval", tmp_path / "pred.pfm", tmp_path / "disp0GT.pfm", "--benchmark",
                     "middlebury", "--json"])
    scores = json.loads(result.output)["all"]
    assert np.isclose(scores["bad1"], 200 / 3) and np.isclose(scores["bad2"], 100 / 3)
    assert scores["avgerr"] == 1.5
    result = invoke(["eval", tmp_path / "pred.pfm", tmp_path / "disp0GT.pfm", "--benchmark",
                     "sceneflow", "--json"])
    assert json.loads(result.output)["all"]["epe"] == 1.5


def test_eval_from_a_zip_scores_what_it_holds_and_refuses_duplicate_names(tmp_path):
    pred, gt = kitti2015_tree(tmp_path)
    with zipfile.ZipFile(tmp_path / "sub.zip", "w") as archive:
        for png in sorted((pred / "disp_0").glob("*.png")):
            archive.write(png, f"disp_0/{png.name}")
    result = invoke(["eval", tmp_path / "sub.zip", gt, "--benchmark", "2015", "--json"])
    assert result.exit_code == 0 and json.loads(result.output)["noc"]["D1-all"] == 100 / 8
    perfect = tmp_path / "perfect.png"
    write_kitti_png(perfect, np.full((2, 2), 10.0))
    with zipfile.ZipFile(tmp_path / "twice.zip", "w") as archive:
        archive.write(pred / "disp_0" / "000000_10.png", "disp_0/000000_10.png")
        archive.write(perfect, "other/000000_10.png")  # same base name: which one is scored?
        archive.write(pred / "disp_0" / "000001_10.png", "disp_0/000001_10.png")
    result = invoke(["eval", tmp_path / "twice.zip", gt, "--benchmark", "2015"])
    assert result.exit_code == 1 and "are both 000000_10.png" in result.output


def test_middlebury_folders_score_each_scene_on_all_and_non_occluded_pixels(tmp_path):
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    for folder in (gt / "Scene1", gt / "Scene2", pred / "Scene1"):
        folder.mkdir(parents=True)
    write_pfm(gt / "Scene1" / "disp0GT.pfm", np.full((1, 4), 10.0, np.float32))
    cv2.imwrite(str(gt / "Scene1" / "mask0nocc.png"), np.array([[255, 255, 128, 255]], np.uint8))
    write_pfm(pred / "Scene1" / "disp0.pfm", np.array([[10.0, 10.0, 14.0, 10.0]], np.float32))
    write_pfm(gt / "Scene2" / "disp0GT.pfm", np.full((1, 4), 20.0, np.float32))  # no mask
    write_kitti_png(pred / "Scene2.png", np.array([[20.0, 20.0, 20.0, 23.0]]))
    write_pfm(pred / "Scene1" / "disp0_other.pfm", np.full((1, 4), 99.0, np.float32))  # later
    result = invoke(["eval", pred, gt, "--benchmark", "middlebury", "--json",
                     "--errors", tmp_path / "errors"])
    assert result.exit_code == 0, result.output
    scores = json.loads(result.output)
    assert scores["images"] == 2
    # all: one pixel in four over 2 px in each scene; avgerr 4/4 and 3/4, the scenes' mean
    assert scores["all"]["bad2"] == 25.0 and scores["all"]["avgerr"] == 0.875
    # non-occluded: Scene1 only (Scene2 has no mask), its occluded 4 px error left out
    assert scores["noc"]["bad2"] == 0.0 and scores["noc"]["avgerr"] == 0.0
    assert sorted(p.name for p in (tmp_path / "errors").iterdir()) == ["Scene1.png",
                                                                       "Scene2.png"]
    (pred / "Scene2.png").unlink()
    result = invoke(["eval", pred, gt, "--benchmark", "middlebury"])
    assert result.exit_code == 1 and "no prediction for scene Scene2" in result.output
    write_pfm(pred / "Scene2.pfm", np.full((2, 4), 20.0, np.float32))
    result = invoke(["eval", pred, gt, "--benchmark", "middlebury"])
    assert result.exit_code == 1 and "Scene2: prediction and GT sizes differ" in result.output


def test_sceneflow_folders_are_pixel_weighted_and_take_the_truth_unsigned(tmp_path):
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    for folder in (gt / "A", gt / "B", pred / "A", pred / "B"):
        folder.mkdir(parents=True)
    write_pfm(gt / "A" / "0006.pfm", np.full((1, 2), -10.0, np.float32))  # right-view sign
    write_kitti_png(pred / "A" / "0006.png", np.array([[10.0, 12.0]]))
    write_pfm(pred / "A" / "0006.pfm", np.full((1, 2), 99.0, np.float32))  # .png comes first
    write_pfm(gt / "B" / "0007.pfm", np.full((1, 4), 5.0, np.float32))
    np.save(pred / "B" / "0007.npy", np.array([[5.0, 5.0, 5.0, 13.0]], np.float32))
    result = invoke(["eval", pred, gt, "--benchmark", "sceneflow", "--json"])
    assert result.exit_code == 0, result.output
    scores = json.loads(result.output)
    assert scores["images"] == 2
    # errors 0, 2 | 0, 0, 0, 8: 10 / 6 px over pixels (the image mean would be 1.5)
    assert np.isclose(scores["all"]["epe"], 10 / 6)
    assert np.isclose(scores["all"]["bad1"], 200 / 6) and np.isclose(scores["all"]["bad3"], 100 / 6)
    (pred / "B" / "0007.npy").unlink()
    result = invoke(["eval", pred, gt, "--benchmark", "sceneflow"])
    assert result.exit_code == 1 and "no prediction for B/0007" in result.output


def test_kitti_error_images_are_the_devkits_of_the_filled_estimate(tmp_path):
    pred, gt = kitti2015_tree(tmp_path)
    # frames large enough for the devkit to paint (it paints 3x3 blocks around inner pixels)
    rng = np.random.default_rng(0)
    for name in ("000000_10.png", "000001_10.png"):
        truth = rng.uniform(5, 50, (6, 7))
        noc = np.where(rng.random((6, 7)) < 0.3, np.nan, truth)
        estimate = truth + rng.normal(0, 4, (6, 7))
        estimate[2, 3] = np.nan  # a hole: filled before the image is drawn
        write_kitti_png(gt / "disp_occ_0" / name, truth)
        write_kitti_png(gt / "disp_noc_0" / name, noc)
        cv2.imwrite(str(gt / "obj_map" / name), np.zeros((6, 7), np.uint8))
        write_kitti_png(pred / "disp_0" / name, estimate)
    result = invoke(["eval", pred, gt, "--benchmark", "2015", "--errors", tmp_path / "errors"])
    assert result.exit_code == 0, result.output
    for name in ("000000_10.png", "000001_10.png"):
        expected = error_image(filled_estimate(read_kitti_png(pred / "disp_0" / name)),
                               read_kitti_png(gt / "disp_occ_0" / name),
                               read_kitti_png(gt / "disp_noc_0" / name))
        written = cv2.imread(str(tmp_path / "errors" / name))[:, :, ::-1]
        assert (written == expected).all() and len(np.unique(expected.reshape(-1, 3), axis=0)) > 3


def test_kitti_eval_reads_a_folder_named_like_a_zip_and_names_what_it_cannot_read(tmp_path):
    pred, gt = kitti2015_tree(tmp_path)
    folder_zip = tmp_path / "preds.zip"
    pred.rename(folder_zip)  # a folder whose name ends in .zip is still a folder
    result = invoke(["eval", folder_zip, gt, "--benchmark", "2015", "--json"])
    assert result.exit_code == 0 and json.loads(result.output)["noc"]["D1-all"] == 100 / 8
    with zipfile.ZipFile(tmp_path / "bad.zip", "w") as archive:
        archive.writestr("disp_0/000000_10.png", b"not a png")
        archive.write(folder_zip / "disp_0" / "000001_10.png", "disp_0/000001_10.png")
    result = invoke(["eval", tmp_path / "bad.zip", gt, "--benchmark", "2015"])
    assert result.exit_code == 1 and f"{tmp_path / 'bad.zip'}:disp_0/000000_10.png" in result.output
    (tmp_path / "notes.txt").write_text("hello")
    result = invoke(["eval", tmp_path / "notes.txt", gt, "--benchmark", "2015"])
    assert result.exit_code == 1 and "notes.txt: not a folder or zip of predictions" in result.output
    result = invoke(["eval", folder_zip, tmp_path, "--benchmark", "2015"])
    assert result.exit_code == 1 and "no disp_occ_0/ folder" in result.output


def test_kitti_sizes_that_differ_are_named(tmp_path):
    pred, gt = kitti2015_tree(tmp_path)
    write_kitti_png(pred / "disp_0" / "000000_10.png", np.full((2, 3), 10.0))
    result = invoke(["eval", pred, gt, "--benchmark", "2015"])
    assert result.exit_code == 1
    assert "000000_10.png: prediction is 3x2, GT is 2x2" in result.output


def test_a_middlebury_file_uses_the_mask_beside_it_grey_or_colour(tmp_path):
    scene = tmp_path / "Scene1"
    scene.mkdir()
    write_pfm(scene / "disp0GT.pfm", np.full((1, 4), 10.0, np.float32))
    write_pfm(tmp_path / "pred.pfm", np.array([[10.0, 10.0, 14.0, 10.0]], np.float32))
    args = ["eval", tmp_path / "pred.pfm", scene / "disp0GT.pfm", "--benchmark", "middlebury",
            "--json"]
    for mask in (np.array([[255, 255, 128, 255]], np.uint8),
                 np.repeat(np.array([[255, 255, 0, 255]], np.uint8)[:, :, None], 3, axis=2)):
        cv2.imwrite(str(scene / "mask0nocc.png"), mask)
        scores = json.loads(invoke(args).output)
        assert scores["all"]["bad2"] == 25.0 and scores["noc"]["bad2"] == 0.0
    result = invoke(["eval", tmp_path, scene / "disp0GT.pfm", "--benchmark", "middlebury"])
    assert result.exit_code == 1
    assert "disp0GT.pfm is a file, so the prediction must be one too" in result.output


def test_middlebury_and_sceneflow_error_images_for_nested_scenes(tmp_path):
    rng = np.random.default_rng(1)  # large enough for the devkit's 3x3 blocks to be painted
    truth = rng.uniform(5, 50, (6, 7)).astype(np.float32)
    truth[0, 0] = np.inf  # no ground truth
    estimate = (truth + rng.normal(0, 4, (6, 7))).astype(np.float32)
    estimate[0, 0], estimate[3, 3] = 10.0, np.nan  # a hole, then filled
    expected = error_image(filled_estimate(estimate), np.where(np.isinf(truth), np.nan, truth))
    assert len(np.unique(expected.reshape(-1, 3), axis=0)) > 3
    for benchmark, gt_file, pred_file, image in [
            ("middlebury", "gt/trainingQ/Adirondack/disp0GT.pfm",
             "pred/trainingQ/Adirondack/disp0.pfm", "trainingQ_Adirondack.png"),
            ("sceneflow", "gt/TEST/A/0006.pfm", "pred/TEST/A/0006.pfm", "TEST_A_0006.png")]:
        root = tmp_path / benchmark
        for name, values in ((gt_file, truth), (pred_file, estimate)):
            (root / name).parent.mkdir(parents=True, exist_ok=True)
            write_pfm(root / name, values)
        errors = root / "errors"
        result = invoke(["eval", root / "pred", root / "gt", "--benchmark", benchmark,
                         "--errors", errors, "--json"])
        assert result.exit_code == 0, result.output
        assert json.loads(result.output)["images"] == 1
        assert [p.name for p in errors.iterdir()] == [image]
        assert (cv2.imread(str(errors / image))[:, :, ::-1] == expected).all()


def test_eval_messages_and_a_nested_errors_folder_made_and_reused(tmp_path):
    pred, gt = kitti2015_tree(tmp_path)
    errors = tmp_path / "a" / "b" / "errors"
    for _ in range(2):  # made with its parents, then reused
        result = invoke(["eval", pred, gt, "--benchmark", "2015", "--errors", errors])
        assert result.exit_code == 0 and len(list(errors.iterdir())) == 2
    result = invoke(["eval", tmp_path / "nothing", gt, "--benchmark", "2015"])
    assert result.exit_code == 1 and "nothing: no such file or folder" in result.output
    (tmp_path / "empty").mkdir()
    result = invoke(["eval", pred, tmp_path / "empty", "--benchmark", "sceneflow"])
    assert result.exit_code == 1 and "empty: no .pfm ground truth found" in result.output
    write_pfm(tmp_path / "t.pfm", np.ones((2, 2), np.float32))
    write_pfm(tmp_path / "p.pfm", np.ones((2, 3), np.float32))
    result = invoke(["eval", tmp_path / "p.pfm", tmp_path / "t.pfm", "--benchmark", "sceneflow"])
    assert result.exit_code == 1 and "t: prediction and GT sizes differ" in result.output


def test_a_middlebury_prediction_as_disp0_png_in_the_scene_folder(tmp_path):
    (tmp_path / "gt" / "Scene3").mkdir(parents=True)
    (tmp_path / "pred" / "Scene3").mkdir(parents=True)
    write_pfm(tmp_path / "gt" / "Scene3" / "disp0GT.pfm", np.full((1, 4), 10.0, np.float32))
    write_kitti_png(tmp_path / "pred" / "Scene3" / "disp0.png", np.array([[10.0, 10, 10, 14]]))
    result = invoke(["eval", tmp_path / "pred", tmp_path / "gt", "--benchmark", "middlebury",
                     "--json"])
    assert result.exit_code == 0 and json.loads(result.output)["all"]["bad2"] == 25.0
