"""`stereo-disp batch` over many machines: shards, manifests, --retry-failed, Ray workers."""
import json
import re
import sys

import cv2
import pytest

from stereo_cli.runs.batch import (BatchOutputs, read_pair, remove_leftovers, run_pair,
                                   skipped_record)
from stereo_cli.runs.outputs import Calibrations
from stereo_cli.runs.manifest import Record, read_records
from stereo_cli.runs.pairs import Pair
from stereo_cli.methods.options import ModelOptions
from stereo_cli.runs.shards import shard_of
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT
from tests.test_cli import run
from tests.test_io import killed_in_the_middle_of_writing

SCENES = ("a", "b", "c", "d", "e", "f", "g")


def make_scene(root, name, width=96):
    left, right = cv2.imread(str(SAMPLE_LEFT)), cv2.imread(str(SAMPLE_RIGHT))
    (root / name).mkdir(parents=True)
    cv2.imwrite(str(root / name / "desk_left.png"), cv2.resize(left, (width, 72)))
    cv2.imwrite(str(root / name / "desk_right.png"), cv2.resize(right, (width, 72)))


def outputs_of(folder):
    """relative path -> bytes, of every file but the manifests."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and not p.name.startswith("manifest")}


@pytest.fixture
def scenes(tmp_path):
    for name in SCENES:
        make_scene(tmp_path / "in", name)
    return tmp_path / "in"


def test_shards_together_write_what_one_run_writes(scenes, tmp_path):
    whole, sharded = tmp_path / "whole", tmp_path / "sharded"
    assert run(["batch", scenes, "-o", whole, "-q", "--threads", "1"]).exit_code == 0
    for k in (1, 2, 3):
        result = run(["batch", scenes, "-o", sharded, "-q", "--threads", "1", "--shard", f"{k}/3"])
        assert result.exit_code == 0, result.output
        mine = sorted(f"{s}/desk" for s in SCENES if shard_of(f"{s}/desk", 3) == k)
        assert f"{len(mine)} of 7 pairs (shard {k}/3): {len(mine)} written" in result.output
        lines = (sharded / f"manifest-{k}-of-3.jsonl").read_text().splitlines()
        assert sorted(json.loads(line)["pair"] for line in lines) == mine
    assert len(outputs_of(whole)) == 14 and outputs_of(sharded) == outputs_of(whole)
    written = [r.pair for r in read_records(sharded) if r.status == "written"]
    assert sorted(written) == [f"{s}/desk" for s in SCENES]  # each pair once, by one shard


def test_a_pair_added_later_is_run_by_its_shard_only(scenes, tmp_path):
    out = tmp_path / "out"
    for k in (1, 2):
        run(["batch", scenes, "-o", out, "-q", "--shard", f"{k}/2"])
    before = {r.pair: r for r in read_records(out)}
    make_scene(scenes, "h")
    owner = shard_of("h/desk", 2)
    for k in (1, 2):
        result = run(["batch", scenes, "-o", out, "-q", "--shard", f"{k}/2"])
        assert result.exit_code == 0
        assert (f"{int(k == owner)} written" in result.output), result.output
    for k in (1, 2):  # the earlier pairs were skipped by the shard that wrote them
        lines = (out / f"manifest-{k}-of-2.jsonl").read_text().splitlines()
        skipped = {json.loads(line)["pair"] for line in lines
                   if json.loads(line)["status"] == "skipped"}
        assert skipped == {p for p in before if shard_of(p, 2) == k}
    assert (out / "h" / "desk.png").is_file()


def test_shard_from_slurm_and_from_the_environment(scenes, tmp_path, monkeypatch):
    monkeypatch.setenv("SLURM_ARRAY_TASK_ID", "2")
    monkeypatch.setenv("SLURM_ARRAY_TASK_MIN", "1")
    monkeypatch.setenv("SLURM_ARRAY_TASK_COUNT", "2")
    result = run(["batch", scenes, "-o", tmp_path / "o1", "-q", "--shard", "slurm"])
    assert "(shard 2/2)" in result.output and (tmp_path / "o1" / "manifest-2-of-2.jsonl").is_file()
    monkeypatch.setenv("STEREO_DISP_SHARD", "k8s/2")
    monkeypatch.setenv("JOB_COMPLETION_INDEX", "0")
    result = run(["batch", scenes, "-o", tmp_path / "o2", "-q"])
    assert "(shard 1/2)" in result.output
    ran = {p.parent.name for p in (tmp_path / "o2").rglob("desk.png")}
    assert ran == {s for s in SCENES if shard_of(f"{s}/desk", 2) == 1}


@pytest.mark.parametrize("shard, message", [("4/3", "1 <= K <= N"), ("x", "K/N, slurm"),
                                            ("slurm", "SLURM_ARRAY_TASK_ID")])
def test_a_bad_shard_is_one_line_and_writes_nothing(scenes, tmp_path, shard, message,
                                                    monkeypatch):
    monkeypatch.delenv("SLURM_ARRAY_TASK_ID", raising=False)
    result = run(["batch", scenes, "-o", tmp_path / "out", "--shard", shard])
    assert result.exit_code == 1 and message in result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_retry_failed_runs_only_the_failed_pairs(scenes, tmp_path):
    out = tmp_path / "out"
    result = run(["batch", scenes, "-o", out, "--retry-failed"])
    assert result.exit_code == 1 and "no manifest" in result.output
    (scenes / "a" / "desk_left.png").write_bytes(b"\x89PNG cut short")
    (scenes / "b" / "desk_right.png").write_bytes(b"")
    result = run(["batch", scenes, "-o", out, "-q"])
    assert result.exit_code == 1
    assert "5 written, 0 skipped (output exists), 2 failed" in result.output
    (record,) = [r for r in read_records(out) if r.pair == "a/desk"]
    assert record.status == "failed" and "not a readable image" in record.error
    make_scene(tmp_path / "fixed", "a")
    (scenes / "a" / "desk_left.png").write_bytes((tmp_path / "fixed/a/desk_left.png").read_bytes())
    (out / "c" / "desk.png").unlink()  # missing, but it did not fail: not retried
    result = run(["batch", scenes, "-o", out, "-q", "--retry-failed"])
    assert result.exit_code == 1 and "1 written, 0 skipped (output exists), 1 failed" in result.output
    assert (out / "a" / "desk.png").is_file() and not (out / "c" / "desk.png").exists()
    result = run(["batch", scenes, "-o", out, "-q", "--retry-failed"])
    assert "0 written" in result.output and "1 failed" in result.output  # b still broken


def test_ray_workers_write_what_one_process_writes(scenes, tmp_path):
    ray = pytest.importorskip("ray")
    (scenes / "broken").mkdir()
    (scenes / "broken" / "x_left.png").write_bytes(b"not an image")
    (scenes / "broken" / "x_right.png").write_bytes(b"not an image")
    single, ray_out = tmp_path / "single", tmp_path / "ray"
    same = ["-q", "--threads", "1", "--runtime", "onnxruntime"]  # bit-identical engines
    assert run(["batch", scenes, "-o", single, *same]).exit_code == 1
    result = run(["batch", scenes, "-o", ray_out, *same, "--ray", "--ray-workers", "2"])
    assert result.exit_code == 1, result.output
    assert "8 pairs: 7 written, 0 skipped (output exists), 1 failed" in result.output
    assert "[Ray, 2 workers]" in result.output and "failed broken/x: " in result.output
    assert len(outputs_of(single)) == 14 and outputs_of(ray_out) == outputs_of(single)
    def what(folder):
        return sorted((r.pair, r.output, r.status, r.error) for r in read_records(folder))
    assert what(ray_out) == what(single)
    assert not ray.is_initialized()  # the cluster started for the run is shut down


@pytest.mark.parametrize("address, message", [
    ("127.0.0.1:1", "no Ray cluster answers there"), ("nonsense", "give HOST:PORT")])
def test_a_ray_address_without_a_cluster_is_one_line(scenes, tmp_path, address, message):
    pytest.importorskip("ray")
    result = run(["batch", scenes, "-o", tmp_path / "out", "--ray", address])
    assert result.exit_code == 1 and message in result.output
    assert len(result.output.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_ray_not_installed_is_one_line(scenes, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    result = run(["batch", scenes, "-o", tmp_path / "out", "--ray"])
    assert result.exit_code == 1 and 'pip install "stereo-disp[ray]"' in result.output
    assert not (tmp_path / "out").exists()


def test_remove_leftovers_deletes_the_temporaries_of_the_pairs_run_only(tmp_path):
    outputs = BatchOutputs(tmp_path, depth=True)
    (tmp_path / "a.png").write_bytes(b"finished")
    for name in ("a.png", "a_color.png", "a_depth.png", "b.png"):
        killed_in_the_middle_of_writing(tmp_path / name)
    (tmp_path / ".a.notes").write_text("the user's own")
    remove_leftovers([Pair(tmp_path / "l.png", tmp_path / "r.png", "a")], outputs)
    names = {p.name for p in tmp_path.iterdir()}
    assert {".a.notes", "a.png"} <= names and (tmp_path / "a.png").read_bytes() == b"finished"
    others = names - {".a.notes", "a.png"}
    assert len(others) == 1 and next(iter(others)).startswith(".b.")  # b was not run here


def test_what_a_pair_writes_and_its_skipped_record(tmp_path):
    outputs = BatchOutputs(tmp_path, fmt="pfm")
    assert outputs.paths("sub/k") == [tmp_path / "sub/k.pfm", tmp_path / "sub/k_color.png",
                                      tmp_path / "sub/k_depth.png", tmp_path / "sub/k.ply",
                                      tmp_path / "sub/k_conf.png"]
    pair = Pair(tmp_path / "l.png", tmp_path / "r.png", "sub/k")
    assert skipped_record(pair, outputs) == Record("sub/k", "sub/k.pfm", "skipped", 0.0)


def test_run_pair_records_its_output_and_what_went_wrong(tmp_path, exported_graphs):
    make_scene(tmp_path / "in", "a", width=96)
    left = tmp_path / "in" / "a" / "desk_left.png"
    narrow = tmp_path / "narrow_right.png"
    cv2.imwrite(str(narrow), cv2.imread(str(left))[:, :64])
    options = ModelOptions(model_path=str(exported_graphs[1]))
    model = options.load()
    outputs = BatchOutputs(tmp_path / "out", depth=True)
    # a calibration for the left image's size (96x72): the pair's sizes still differ
    calib = tmp_path / "calib.json"
    calib.write_text(json.dumps({"fx": 100.0, "cx0": 48.0, "cx1": 48.0, "cy": 36.0,
                                 "baseline_meters": 0.1, "width": 96, "height": 72}))
    calibrations = Calibrations(str(calib), {})

    def run_one(left_path, right_path, key, outputs=outputs, calibrations=calibrations):
        pair = Pair(left_path, right_path, key)
        return run_pair(pair, read_pair(pair), model, options, outputs, calibrations)

    record = run_one(left, narrow, "sub/a")
    assert (record.pair, record.output, record.status) == ("sub/a", "sub/a.png", "failed")
    assert "left is 96x72 but right is 64x72" in record.error
    record = run_one(tmp_path / "none.png", narrow, "b")
    assert (record.output, record.status) == ("b.png", "failed") and "none.png" in record.error
    right = tmp_path / "in" / "a" / "desk_right.png"
    for key in ("sub/a", "sub/b"):  # the second into the folder the first made
        record = run_one(left, right, key)
        assert (record.output, record.status, record.error) == (f"{key}.png", "written", None)
        assert 0.0 < record.seconds < 60.0
    assert sorted(p.name for p in (tmp_path / "out" / "sub").iterdir()) == [
        "a.png", "a_color.png", "a_depth.png", "b.png", "b_color.png", "b_depth.png"]
    # depth asked for without any calibration: the disparity alone
    (tmp_path / "bare").mkdir()
    record = run_one(left, right, "c", BatchOutputs(tmp_path / "bare", depth=True, points=True),
                     Calibrations(None, {}))
    assert record.status == "written"
    assert sorted(p.name for p in (tmp_path / "bare").iterdir()) == ["c.png", "c_color.png"]
    # points nearer than 1 mm: none
    (tmp_path / "near").mkdir()
    run_one(left, right, "d", BatchOutputs(tmp_path / "near", points=True, colour=False,
                                           max_depth_m=0.001))
    assert b"element vertex 0\n" in (tmp_path / "near" / "d.ply").read_bytes()


def test_the_summary_line_and_the_progress_bar_on_stderr(scenes, tmp_path):
    out = tmp_path / "out"
    same = ["--threads", "1", "--runtime", "onnxruntime", "--no-color"]
    first = run(["batch", scenes, "-o", out, *same])
    assert first.exit_code == 0, first.output
    assert first.stderr == "pairs\n"  # click's bar, one label line where stderr is no terminal
    assert re.fullmatch(r"7 pairs: 7 written, 0 skipped \(output exists\), 0 failed, "
                        r"\d+\.\d\d pairs/s  \[sgbm-fused: OpenCV SGBM \+ iresnet-eighth-i2\.onnx "
                        r"\(eighth, i2, fp32, onnxruntime\)\]\n", first.stdout), first.stdout
    again = run(["batch", scenes, "-o", out, *same, "-q"])
    assert again.exit_code == 0 and again.stderr == ""
    assert again.stdout == "7 pairs: 0 written, 7 skipped (output exists), 0 failed\n"
    (out / "a" / "desk.png").write_bytes(b"stale")
    redone = run(["batch", scenes, "-o", out, *same, "-q", "--overwrite"])
    assert redone.stdout.startswith("7 pairs: 7 written, 0 skipped (output exists), 0 failed")
    assert cv2.imread(str(out / "a" / "desk.png"), cv2.IMREAD_UNCHANGED).shape == (72, 96)


@pytest.mark.parametrize("flags", [["--depth"], ["--points"], ["--depth", "--points"]])
def test_depth_or_points_without_a_calibration_stop_before_any_pair(scenes, tmp_path, flags):
    result = run(["batch", scenes, "-o", tmp_path / "out", *flags])
    assert result.exit_code == 1 and not (tmp_path / "out").exists()
    assert result.output == ("Error: --depth and --points need --calib FILE, "
                             "--focal/--baseline or --rectify CALIB\n")


def test_batch_points_leave_out_what_is_beyond_max_depth(scenes, tmp_path):
    import numpy as np
    from plyfile import PlyData

    calibration = ["--focal", "100", "--baseline", "0.1", "--points", "-q", "--no-color"]
    assert run(["batch", scenes / "a", "-o", tmp_path / "all", *calibration]).exit_code == 0
    every = PlyData.read(str(tmp_path / "all" / "desk.ply"))["vertex"]["z"]
    cut = float(np.median(every))
    assert run(["batch", scenes / "a", "-o", tmp_path / "near", *calibration,
                "--max-depth", str(cut)]).exit_code == 0
    near = PlyData.read(str(tmp_path / "near" / "desk.ply"))["vertex"]["z"]
    assert near.max() <= cut and 0 < len(near) < len(every)


@pytest.mark.parametrize("clock, rate", [((100.0, 104.0), ", 1.75 pairs/s"), ((100.0, 100.0), "")])
def test_the_rate_is_pairs_written_per_second_of_the_run(scenes, tmp_path, monkeypatch, clock,
                                                         rate):
    from types import SimpleNamespace

    from stereo_cli.commands import batch_command

    readings = iter(clock)  # the run's start, then its end
    monkeypatch.setattr(batch_command, "time", SimpleNamespace(perf_counter=lambda: next(readings)))
    result = run(["batch", scenes, "-o", tmp_path / "out", "-q", "--no-color", "--runtime",
                  "onnxruntime"])
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith(f"7 pairs: 7 written, 0 skipped (output exists), 0 failed"
                                    f"{rate}  [")


def test_a_short_batch_runs_in_onnxruntime_under_auto(scenes, tmp_path):
    pytest.importorskip("openvino")  # without it, auto is onnxruntime whatever the count
    result = run(["batch", scenes / "a", "-o", tmp_path / "out", "-q", "--no-color"])
    assert result.exit_code == 0 and result.stdout.endswith(", fp32, onnxruntime)]\n")


def test_a_ray_batch_with_nothing_left_to_do_names_no_engine(scenes, tmp_path):
    pytest.importorskip("ray")
    out = tmp_path / "out"
    assert run(["batch", scenes, "-o", out, "-q", "--no-color"]).exit_code == 0
    result = run(["batch", scenes, "-o", out, "-q", "--no-color", "--ray"])  # no cluster needed
    assert result.exit_code == 0
    assert result.stdout == "7 pairs: 0 written, 7 skipped (output exists), 0 failed\n"


def test_a_shard_run_again_counts_its_pairs_as_skipped(scenes, tmp_path):
    out = tmp_path / "out"
    first = run(["batch", scenes, "-o", out, "-q", "--no-color", "--shard", "1/3"])
    count = int(first.stdout.split(" of ")[0])
    assert count > 0 and first.stdout.startswith(f"{count} of 7 pairs (shard 1/3): {count} "
                                                 "written")
    again = run(["batch", scenes, "-o", out, "-q", "--no-color", "--shard", "1/3"])
    assert again.stdout == (f"{count} of 7 pairs (shard 1/3): 0 written, {count} skipped "
                            "(output exists), 0 failed\n")


def test_the_pipelined_batch_writes_exactly_what_pairs_run_one_by_one_write(scenes, tmp_path,
                                                                          exported_graphs):
    """`batch` writes each pair's files while the next pair runs: the same bytes as running
    each pair alone and then writing it, and the records in the pairs' order."""
    from stereo_cli.colormap import Colouring
    from stereo_cli.runs.pairs import find_pairs

    bad = scenes / "zz_bad"
    bad.mkdir()
    (bad / "desk_left.png").write_bytes(b"not a png")
    (bad / "desk_right.png").write_bytes(b"not a png")
    result = run(["batch", scenes, "-o", tmp_path / "piped", "--model", exported_graphs[1],
                  "--legend", "-q"])
    assert result.exit_code == 1  # the bad pair, reported and skipped
    options = ModelOptions(model_path=str(exported_graphs[1]))
    model = options.load()
    outputs = BatchOutputs(tmp_path / "alone", colouring=Colouring(legend=True))
    statuses = []
    for pair in find_pairs(scenes):
        statuses.append(run_pair(pair, read_pair(pair), model, options, outputs,
                                 Calibrations(None, {})).status)
    assert statuses == ["written"] * len(SCENES) + ["failed"]
    assert outputs_of(tmp_path / "piped") == outputs_of(tmp_path / "alone")
    records = read_records(tmp_path / "piped")
    assert [r.pair for r in records] == [p.key for p in find_pairs(scenes)]
    assert [r.status for r in records] == statuses
