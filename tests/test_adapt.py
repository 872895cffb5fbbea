"""python -m export.adapt: SGBM's labels by hand, the loss going down, graphs the command
runs, Ctrl-C, --resume, the report, and each bad input's one line."""
import json
import shutil
import signal
import subprocess
import sys
import time

import cv2
import numpy as np
import onnx
import pytest
import torch

import export.adapt.rounds
from export.adapt import (AdaptPair, AdaptRecipe, adaptation_loss, begin_second_round, main,
                          own_consistent_anchor, pair_proxies, random_crop, read_pairs,
                          input_pairs, save, scheduled_lr, sgbm_labels)
from stereo_cli.methods.fusion import behind_background
from tests.conftest import REPO, SAMPLE_LEFT, SAMPLE_RIGHT, offset_model

EXE = shutil.which("stereo-disp")


def textured_pair(shift_px: int = 8, size=(96, 160), seed=0):
    """A random texture seen at a constant disparity: left(x) = right(x - shift)."""
    rng = np.random.default_rng(seed)
    right = np.repeat(rng.uniform(0, 255, (size[0], size[1] + shift_px))[:, :, None], 3, axis=2)
    right = np.kron(right[::2, ::2], np.ones((2, 2, 1)))[:size[0], :size[1] + shift_px]
    left = right[:, :size[1]].astype(np.float32)
    return left, right[:, shift_px:shift_px + size[1]].astype(np.float32)


def test_sgbm_labels_by_hand():
    left, right = textured_pair(8)
    labels = sgbm_labels(left, right)
    assert labels.shape == left.shape[:2] and labels.dtype == np.float32
    kept = np.isfinite(labels)
    # every kept pixel holds the true disparity, the border SGBM cannot match holds none
    assert kept[:, 40:-8].mean() > 0.9
    assert np.abs(labels[kept] - 8.0).max() <= 0.5
    # nothing where the left view has no match (x < 8) or SGBM's block leaves the image
    assert not kept[:, :8].any() and not kept[:, -3:].any()
    assert not kept[:3].any() and not kept[-3:].any()


def test_sgbm_labels_keep_only_the_confident_matches():
    from stereo_cli.methods import ClassicalMethod, predict_with_confidence

    left, right = textured_pair(8)
    right[:, 60:90] = 128.0  # a flat band: SGBM's matches beside it are less sure
    every = sgbm_labels(left, right)
    _, confidence = predict_with_confidence(ClassicalMethod(), left, right)
    threshold = float(np.median(confidence[np.isfinite(every)]))
    confident = sgbm_labels(left, right, min_confidence=threshold)
    # exactly the labels whose confidence reaches the threshold, with the same values
    assert np.array_equal(np.isfinite(confident),
                          np.isfinite(every) & (confidence >= threshold))
    assert np.array_equal(confident[np.isfinite(confident)], every[np.isfinite(confident)])
    assert 0 < np.isfinite(confident).sum() < np.isfinite(every).sum()


def test_learning_rate_schedules_by_hand():
    assert [scheduled_lr(2e-4, "constant", d) for d in (0, 0.5, 1)] == [2e-4] * 3
    # (1 + cos(pi d)) / 2: 1 at the start, 1/2 at mid-run, (1 + cos(pi/3)) / 2 = 3/4 at a
    # third, 0 at the end and beyond it (a run's last step may pass its budget)
    cosine = [scheduled_lr(2e-4, "cosine", d) for d in (0, 1 / 3, 0.5, 1, 1.2)]
    assert cosine == pytest.approx([2e-4, 1.5e-4, 1e-4, 0, 0], abs=1e-12)


def test_behind_anchor_by_hand():
    # one row: labels 10 | hole | 4, one fully unlabelled row below (its column fill)
    labels = np.array([[10, np.nan, np.nan, 4], [np.nan] * 4], np.float32)
    network = np.array([[9, 12, 3, 8], [20, 1, 7, 2]], np.float32)
    anchor = behind_background(network, labels)
    # the row's hole fills with min(10, 4) = 4: the network's 12 is nearer, so 4; its 3 stays;
    # the labelled pixels' anchors do not count (the loss reads the anchor in holes only), but
    # are min(network, label) all the same; the empty row takes the row above's values
    assert anchor.dtype == np.float32
    assert np.array_equal(anchor, [[9, 4, 3, 4], [10, 1, 4, 2]])


def test_second_round_anchor_by_hand():
    previous = np.array([[7, 7, 7, 7, 7, 7]], np.float32)
    own_left = np.full((1, 6), 2.0, np.float32)
    own_right = np.array([[2, 2, 2, 9, 9, 9]], np.float32)
    # x - 2 leaves the right view at x = 0, 1; x = 2, 3, 4 find 2 there; x = 5 finds 9
    assert np.array_equal(own_consistent_anchor(previous, own_left, own_right),
                          [[7, 7, 2, 2, 2, 7]])
    # within the tolerance a 0.5 px difference confirms, beyond it not
    assert np.array_equal(own_consistent_anchor(previous, own_left, own_right + 0.5, 0.4),
                          previous)


def test_the_second_round_checks_the_left_estimate_against_the_right_views(monkeypatch):
    """begin_second_round asks the model for the left view's and the mirrored (right view's)
    estimate; with those of test_second_round_anchor_by_hand, its anchor by hand."""
    asked = []

    def estimate(model, pair, iterations, mirrored=False):
        asked.append((pair.key, iterations, mirrored))
        return np.array([[2, 2, 2, 9, 9, 9]] if mirrored else [[2] * 6], np.float32)
    monkeypatch.setattr(export.adapt.rounds, "estimate", estimate)
    pair = AdaptPair("a", np.zeros((1, 6, 3), np.float32), np.zeros((1, 6, 3), np.float32),
                     anchor=np.full((1, 6), 7.0, np.float32))
    begin_second_round(None, [pair], AdaptRecipe(iterations=3, anchor="network"))
    assert sorted(asked) == [("a", 3, False), ("a", 3, True)]
    assert np.array_equal(pair.anchor, [[7, 7, 2, 2, 2, 7]])


@pytest.mark.parametrize("step, seconds", [(None, None), (40, 12.5)])
def test_an_adapted_checkpoint_carries_its_starts_step_and_time(tmp_path, step, seconds):
    """export.train --resume reads the adapted checkpoint's step and wall time: the start's,
    or 0 where the start has none."""
    model = torch.nn.Linear(2, 1)
    start = {"recipe": {"preset": "eighth"}}
    start.update({} if step is None else {"step": step, "wall_seconds": seconds})
    saved = save(tmp_path / "adapted.pt", model, torch.optim.Adam(model.parameters()),
                 AdaptRecipe(), start, {"steps": 3})
    loaded = torch.load(tmp_path / "adapted.pt", weights_only=False)
    assert loaded["step"] == saved["step"] == (0 if step is None else step)
    assert loaded["wall_seconds"] == saved["wall_seconds"] == (0.0 if step is None else seconds)
    assert loaded["adaptation"]["steps"] == 3


def test_proxies_by_hand():
    left, right = textured_pair(8)
    labels = np.full(left.shape[:2], 8.0, np.float32)
    labels[:, :20] = np.nan
    truth = np.full(left.shape[:2], 8.0, np.float32)
    pair = AdaptPair("p", left, right, labels=labels, truth=truth)
    exact = np.full(left.shape[:2], 8.0, np.float32)
    found = pair_proxies(pair, exact, exact)
    assert found["sgbm_agreement"] == 100.0 and found["epe"] == 0.0 and found["bad2"] == 0.0
    # x - 8 falls outside the right view for the first 8 columns: those are not consistent
    assert found["consistent"] == pytest.approx(100 * (160 - 8) / 160)
    assert found["photometric"] < 1e-3
    off = pair_proxies(pair, exact + 3.0, exact + 3.0)
    assert off["sgbm_agreement"] == 0.0 and off["epe"] == 3.0 and off["bad2"] == 100.0
    assert off["photometric"] > 10
    # agreement is within 1 px: 1.5 px off agrees nowhere, 0.5 px everywhere
    assert pair_proxies(pair, exact + 1.5, exact + 1.5)["sgbm_agreement"] == 0.0
    assert pair_proxies(pair, exact + 0.5, exact + 0.5)["sgbm_agreement"] == 100.0


def test_the_report_table_keeps_a_row_known_on_one_side_only():
    from export.adapt import report_table

    def scores(epe):
        known = {"sgbm_agreement": 90.0, "photometric": 5.0, "consistent": 80.0}
        return {"before": {**known, **epe}, "after": {**known, **epe}}
    report = {"method": "iresnet", "held_out": scores({}),  # no ground truth held out
              "adapted_on": scores({"epe": 1.25})}
    table = report_table(report)
    assert "| iresnet: EPE (px), ground truth |  |  | 1.25 | 1.25 |" in table
    assert "bad-2" not in table  # known nowhere: no row


def test_by_default_every_pair_is_adapted_on():
    from export.adapt import parse_args

    args = parse_args(["pairs", "-o", "out"])
    assert args.holdout == 0 and args.start is None and not args.resume


def test_a_few_steps_lower_the_loss_on_one_crop():
    torch.manual_seed(0)
    model = offset_model()
    model.train()
    left, right = textured_pair(8, size=(128, 256))
    labels = sgbm_labels(left, right)
    pair = AdaptPair("p", left, right, labels=labels, anchor=np.full(labels.shape, 20.0,
                                                                     np.float32))
    crops = random_crop(np.random.default_rng(0), pair, (128, 256))
    recipe = AdaptRecipe(lr=1e-3, anchor_weight=0.1)
    optimizer = torch.optim.Adam(model.parameters(), lr=recipe.lr)
    first, _ = adaptation_loss(model, crops, recipe)
    for _ in range(8):
        loss, parts = adaptation_loss(model, crops, recipe)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    last, parts = adaptation_loss(model, crops, recipe)
    assert float(last) < 0.8 * float(first)
    assert set(parts) == {"labels", "photometric", "anchor"}
    # the loss is the recipe's weighted sum of its parts
    assert float(last) == pytest.approx(
        recipe.label_weight * parts["labels"] + recipe.photometric_weight *
        parts["photometric"] + recipe.anchor_weight * parts["anchor"], rel=1e-5)
    assert min(parts.values()) > 0


def test_a_crop_larger_than_the_pair_shrinks_to_multiples_of_64():
    left, right = textured_pair(8, size=(100, 150))
    full = np.full((100, 150), 8.0, np.float32)
    pair = AdaptPair("p", left, right, labels=full, anchor=full)
    crops = random_crop(np.random.default_rng(0), pair, (128, 256))
    assert crops["left"].shape == (1, 3, 64, 128) and crops["labels"].shape == (1, 1, 64, 128)


@pytest.fixture(scope="module")
def pairs_folder(tmp_path_factory):
    """Two small pairs in the *_left / *_right layout (the sample pair, halved)."""
    import cv2
    folder = tmp_path_factory.mktemp("pairs")
    for name, shift in (("a", 0), ("b", 16)):
        for side, path in (("left", SAMPLE_LEFT), ("right", SAMPLE_RIGHT)):
            image = cv2.resize(cv2.imread(str(path)), (320, 240))
            cv2.imwrite(str(folder / f"{name}_{side}.png"), np.roll(image, shift, axis=1))
    return folder


@pytest.fixture(scope="module")
def small_checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("start") / "start.pt"
    torch.save({"model": offset_model().state_dict(), "recipe": {"preset": "eighth"},
                "step": 7}, path)
    return path


def adapt_command(*args, timeout=600, **kwargs):
    return subprocess.run([sys.executable, "-m", "export.adapt", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO, **kwargs)


def test_steps_write_graphs_the_command_runs_and_a_report(pairs_folder, small_checkpoint,
                                                          tmp_path):
    out = tmp_path / "adapted"
    result = adapt_command(pairs_folder, "-o", out, "--from", small_checkpoint, "--steps", 3,
                           "--holdout", 1, "--crop", 128, 256, "--no-progress",
                           "--lr-schedule", "cosine", "--anchor", "behind", "--second-round",
                           0.5)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "3 steps" in result.stdout
    # the network's proxies, then the default method's with the network before and after
    assert "| iresnet: left-right consistent (%) |" in result.stdout
    assert "| sgbm-fused: left-right consistent (%) |" in result.stdout
    assert sorted(p.name for p in out.iterdir()) == [
        "adapted.pt", "iresnet-eighth-i1.onnx", "iresnet-eighth-i2.onnx",
        "iresnet-eighth-i3.onnx", "report.json"]
    report = json.loads((out / "report.json").read_text())
    assert report["steps"] == 3 and report["pairs"] == 1
    assert report["held_out_pairs"] == ["b"] and report["adapted_on_pairs"] == ["a"]
    for part in ("held_out", "adapted_on"):
        for when in ("before", "after"):
            for scores in (report, report["sgbm_fused"]):
                assert set(scores[part][when]) == {"sgbm_agreement", "photometric",
                                                   "consistent"}
    # sgbm-fused takes SGBM's kept matches as they are: it agrees with nearly all of them
    assert report["sgbm_fused"]["held_out"]["after"]["sgbm_agreement"] > 90
    metadata = {p.key: p.value for p in onnx.load(out / "iresnet-eighth-i2.onnx").metadata_props}
    assert metadata["stereo_disp.adapted_from"] == "start.pt"
    assert json.loads(metadata["stereo_disp.adapted_steps"]) == 3
    assert json.loads(metadata["stereo_disp.adapted_losses"]) == {
        "labels": 1.0, "label_confidence": AdaptRecipe().label_confidence, "photometric": 0.2,
        "anchor": AdaptRecipe().anchor_weight, "anchor_target": "behind", "second_round": 0.5,
        "replay": AdaptRecipe().replay}
    assert json.loads(metadata["stereo_disp.adapted_recipe"])["lr_schedule"] == "cosine"
    checkpoint = torch.load(out / "adapted.pt", weights_only=False)
    assert checkpoint["adaptation"]["second_round_done"] is True
    # the report's minutes are the checkpoint's seconds, to the hundredth
    assert report["minutes"] == round(checkpoint["adaptation"]["seconds"] / 60, 2)
    # the last of 3 steps ran at 2/3 of the run: (1 + cos(2 pi / 3)) / 2 = 1/4 of the lr
    assert checkpoint["optimizer"]["param_groups"][0]["lr"] == pytest.approx(
        AdaptRecipe().lr / 4)
    for method in ("iresnet", "sgbm-fused"):
        run = subprocess.run([EXE, pairs_folder / "a_left.png", pairs_folder / "a_right.png",
                              "-o", tmp_path / f"{method}.png", "--model",
                              out / "iresnet-eighth-i2.onnx", "--method", method,
                              "--confidence", tmp_path / f"{method}_conf.png"],
                             capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        assert (tmp_path / f"{method}_conf.png").is_file()  # the shipped graph's fit came along
    resumed = adapt_command(pairs_folder, "-o", out, "--resume", "--steps", 5, "--holdout", 1,
                            "--no-progress")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert json.loads((out / "report.json").read_text())["steps"] == 5


def test_ctrl_c_leaves_a_checkpoint_and_graphs(pairs_folder, small_checkpoint, tmp_path):
    out = tmp_path / "adapted"
    process = subprocess.Popen(
        [sys.executable, "-m", "export.adapt", str(pairs_folder), "-o", str(out), "--from",
         str(small_checkpoint), "--crop", "128", "256", "--no-progress", "--minutes", "5"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    while True:  # the loop has begun once it says so
        line = process.stderr.readline()
        assert line, "the command ended before adapting"
        if line.startswith("adapting on"):
            break
    time.sleep(1.0)
    process.send_signal(signal.SIGINT)
    stdout, _ = process.communicate(timeout=300)
    assert process.returncode == 130
    assert "(interrupted: saved)" in stdout
    assert sorted(p.name for p in out.iterdir()) == [
        "adapted.pt", "iresnet-eighth-i1.onnx", "iresnet-eighth-i2.onnx",
        "iresnet-eighth-i3.onnx", "report.json"]
    assert json.loads((out / "report.json").read_text())["interrupted"] is True


def test_pairs_from_a_list_file_relative_to_it(tmp_path, pairs_folder):
    listing = pairs_folder / "pairs.txt"
    listing.write_text("# two views a line\na_left.png a_right.png\n")
    pairs = input_pairs(str(listing))
    assert [(p.left.name, p.right.name, p.key) for p in pairs] == [
        ("a_left.png", "a_right.png", "a_left")]
    assert read_pairs(pairs)[0].left.shape == (240, 320, 3)
    listing.unlink()


@pytest.mark.parametrize("case, message", [
    ("empty", "no stereo pairs found"),
    ("sizes", "a rectified pair has one size"),
    ("holdout", "leaves none to adapt on"),
    ("from", "not a checkpoint of export.train"),
    ("exists", "holds an adaptation already: --resume"),
    ("line", "a line names two images"),
    ("confidence", "--label-confidence is a confidence, in [0, 1]"),
    ("second-round", "--second-round is a share of the run, in [0, 1)"),
    ("torch", "pip install torch==2.13.0 && pip install 'stereo-disp[train]'"),
])
def test_bad_inputs_are_one_line(tmp_path, pairs_folder, case, message, capsys):
    import cv2
    folder = tmp_path / "in"
    folder.mkdir()
    out = tmp_path / "out"
    args = [folder, "-o", out]
    if case == "sizes":
        cv2.imwrite(str(folder / "x_left.png"), np.zeros((100, 120, 3), np.uint8))
        cv2.imwrite(str(folder / "x_right.png"), np.zeros((100, 128, 3), np.uint8))
    elif case == "confidence":
        args = [pairs_folder, "-o", out, "--label-confidence", "1.5"]
    elif case == "second-round":
        args = [pairs_folder, "-o", out, "--second-round", "1"]
    elif case in ("holdout", "from", "exists", "torch"):
        args = [pairs_folder, "-o", out, "--holdout", "2" if case == "holdout" else "0"]
        if case == "from":
            (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
            args += ["--from", tmp_path / "bad.pt"]
        if case == "exists":
            out.mkdir()
            (out / "adapted.pt").write_bytes(b"")
    elif case == "line":
        (tmp_path / "list.txt").write_text("only_one.png\n")
        args = [tmp_path / "list.txt", "-o", out]
    if case == "torch":
        code = ("import sys; sys.modules['torch'] = None; from export.adapt import main; "
                f"main({[str(a) for a in args]!r})")
        result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                cwd=REPO)
        assert result.returncode == 1 and result.stderr.splitlines() == [
            "Error: python -m export.adapt trains with torch: " + message]
        return
    with pytest.raises(SystemExit) as stopped:
        main([str(a) for a in args])
    assert stopped.value.code == 1
    error = capsys.readouterr().err
    assert len(error.splitlines()) == 1 and message in error
    if case != "exists":
        assert not out.exists()


def test_ground_truth_beside_a_middlebury_scene_and_a_kitti_frame(tmp_path):
    from export.adapt import ground_truth_beside
    from stereo_cli.io.files import write_kitti_png, write_pfm
    from stereo_cli.runs.pairs import Pair

    scene = tmp_path / "scene"
    scene.mkdir()
    truth = np.full((4, 6), 3.5, np.float32)
    truth[0, 0] = np.inf
    write_pfm(scene / "disp0.pfm", truth)
    found = ground_truth_beside(Pair(scene / "im0.png", scene / "im1.png", "scene/disp0"))
    assert np.isnan(found[0, 0]) and (found.ravel()[1:] == 3.5).all()
    (tmp_path / "kitti" / "image_2").mkdir(parents=True)
    (tmp_path / "kitti" / "disp_noc_0").mkdir()
    write_kitti_png(tmp_path / "kitti" / "disp_noc_0" / "000001_10.png", truth)
    frame = Pair(tmp_path / "kitti/image_2/000001_10.png",
                 tmp_path / "kitti/image_3/000001_10.png", "000001_10")
    assert np.allclose(ground_truth_beside(frame)[0, 1:], 3.5)
    assert ground_truth_beside(Pair(scene / "a_left.png", scene / "a_right.png", "a")) is None


def test_a_refiner_adapts_too(pairs_folder, tmp_path):
    out = tmp_path / "refiner"
    result = adapt_command(pairs_folder, "-o", out, "--from",
                           REPO / "models" / "fused-refiner-eighth.pt", "--steps", 2,
                           "--crop", 128, 256, "--replay", 0.5, "--no-progress")
    assert result.returncode == 0, result.stderr[-2000:]
    assert "--method sgbm-refined --model" in result.stdout
    graph = out / "fused-refiner-eighth-i1.onnx"
    run = subprocess.run([EXE, pairs_folder / "a_left.png", pairs_folder / "a_right.png", "-o",
                          tmp_path / "d.png", "--model", graph, "--method", "sgbm-refined"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr


def test_ground_truth_of_another_size_is_left_out(tmp_path):
    from export.adapt import read_pairs
    from stereo_cli.io.files import write_pfm
    from stereo_cli.runs.pairs import Pair

    rng = np.random.default_rng(0)
    pairs = []
    for name, truth_shape in (("fits", (64, 80)), ("other", (32, 40))):
        scene = tmp_path / name
        scene.mkdir()
        for view in ("im0", "im1"):
            cv2.imwrite(str(scene / f"{view}.png"),
                        (rng.random((64, 80, 3)) * 255).astype(np.uint8))
        write_pfm(scene / "disp0.pfm", np.full(truth_shape, 4.0, np.float32))
        pairs.append(Pair(scene / "im0.png", scene / "im1.png", name))
    fits, other = read_pairs(pairs)
    assert fits.truth is not None and fits.truth.shape == (64, 80)
    assert other.truth is None  # a map of another size is not this pair's
