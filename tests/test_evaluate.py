import json

import cv2
import numpy as np
from click.testing import CliRunner

from stereo_cli.cli import main
from stereo_cli.io import write_kitti_png, write_pfm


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
    table = invoke(["eval", pred, gt, "--benchmark", "2015"])
    assert "D1-all" in table.output and "noc" in table.output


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
    import zipfile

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
