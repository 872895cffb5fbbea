"""stereo_cli.network.openvino_cache: OpenVINO's compiled models kept on disk; keyed by what the
compile depends on, and never the reason a run fails."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stereo_cli.network.openvino_cache import (BLOB_SUFFIX, CompiledModelCache, cache_folder,
                                       cache_key, graph_digest)


def test_the_folder_follows_the_environment(tmp_path):
    assert cache_folder({"STEREO_DISP_CACHE_DIR": str(tmp_path)}) == tmp_path
    assert cache_folder({"XDG_CACHE_HOME": "/x/cache"}) == Path("/x/cache/stereo-disp/openvino")
    for off in ("off", "0", "no", "OFF"):
        assert cache_folder({"STEREO_DISP_CACHE": off, "STEREO_DISP_CACHE_DIR": "/y"}) is None


def test_the_key_changes_with_the_graph_the_engine_the_size_and_the_settings(tmp_path):
    a, b = tmp_path / "a.onnx", tmp_path / "b.onnx"
    a.write_bytes(b"graph one")
    b.write_bytes(b"graph two")
    key = cache_key(graph_digest([a]), "2026.5", (1, 3, 64, 128), {"THREADS": 2})
    assert key == cache_key(graph_digest([a]), "2026.5", (1, 3, 64, 128), {"THREADS": 2})
    assert key != cache_key(graph_digest([b]), "2026.5", (1, 3, 64, 128), {"THREADS": 2})
    assert key != cache_key(graph_digest([a]), "2026.6", (1, 3, 64, 128), {"THREADS": 2})
    assert key != cache_key(graph_digest([a]), "2026.5", (1, 3, 64, 192), {"THREADS": 2})
    assert key != cache_key(graph_digest([a]), "2026.5", (1, 3, 64, 128), {"THREADS": 1})
    weights = tmp_path / "a.weights"
    weights.write_bytes(b"w1")
    with_weights = graph_digest([a, weights])
    weights.write_bytes(b"w2")
    assert graph_digest([a, weights]) != with_weights  # the external weights count too


def test_a_folder_that_cannot_be_made_is_skipped(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    cache = CompiledModelCache(blocker / "cache")
    assert cache.write("k", b"blob") is False and cache.read("k") is None
    assert CompiledModelCache(None).write("k", b"blob") is False


def feed():
    rng = np.random.default_rng(0)
    left = (rng.random((64, 128, 3)) * 255).astype(np.float32)
    return left, np.roll(left, -3, axis=1)


def run_openvino(graph, monkeypatch, folder):
    from stereo_cli.network.session import StereoModel

    monkeypatch.setenv("STEREO_DISP_CACHE_DIR", str(folder))
    monkeypatch.delenv("STEREO_DISP_CACHE", raising=False)
    return StereoModel(str(graph), runtime="openvino").predict(*feed())


def test_a_cached_graph_gives_the_disparities_of_a_fresh_compile(exported_graphs, tmp_path,
                                                                 monkeypatch):
    pytest.importorskip("openvino")
    monkeypatch.setenv("STEREO_DISP_CACHE", "off")
    from stereo_cli.network.session import StereoModel

    fresh = StereoModel(str(exported_graphs[1]), runtime="openvino").predict(*feed())
    first = run_openvino(exported_graphs[1], monkeypatch, tmp_path / "cache")
    blobs = list((tmp_path / "cache").glob(f"*{BLOB_SUFFIX}"))
    assert len(blobs) == 1 and blobs[0].stat().st_size > 0
    stamp = blobs[0].stat().st_mtime_ns
    again = run_openvino(exported_graphs[1], monkeypatch, tmp_path / "cache")
    assert blobs[0].stat().st_mtime_ns == stamp  # imported, not compiled and written again
    np.testing.assert_array_equal(first, fresh)
    np.testing.assert_array_equal(again, fresh)


def test_a_corrupt_blob_is_compiled_afresh_and_replaced(exported_graphs, tmp_path, monkeypatch):
    pytest.importorskip("openvino")
    expected = run_openvino(exported_graphs[1], monkeypatch, tmp_path / "cache")
    blob = next((tmp_path / "cache").glob(f"*{BLOB_SUFFIX}"))
    good = blob.read_bytes()
    blob.write_bytes(good[:len(good) // 3])  # truncated, as a full disk or a kill leaves it
    np.testing.assert_array_equal(run_openvino(exported_graphs[1], monkeypatch,
                                               tmp_path / "cache"), expected)
    assert blob.stat().st_size == len(good)


def test_an_unusable_folder_only_loses_the_cache(exported_graphs, tmp_path, monkeypatch):
    pytest.importorskip("openvino")
    blocker = tmp_path / "file"
    blocker.write_text("a file where the folder would be")
    disparity = run_openvino(exported_graphs[1], monkeypatch, blocker / "cache")
    assert disparity.shape == (64, 128) and np.isfinite(disparity).all()


def test_two_processes_compiling_one_size_at_once_both_run(exported_graphs, tmp_path):
    pytest.importorskip("openvino")
    script = ("import sys, numpy as np\n"
              "from stereo_cli.network.session import StereoModel\n"
              "rng = np.random.default_rng(0)\n"
              "left = (rng.random((64, 128, 3)) * 255).astype(np.float32)\n"
              "d = StereoModel(sys.argv[1], runtime='openvino').predict(left, "
              "np.roll(left, -3, axis=1))\n"
              "np.save(sys.argv[2], d)\n")
    env = {**os.environ, "STEREO_DISP_CACHE_DIR": str(tmp_path / "cache")}
    env.pop("STEREO_DISP_CACHE", None)
    runs = [subprocess.Popen([sys.executable, "-c", script, str(exported_graphs[1]),
                              str(tmp_path / f"{i}.npy")], env=env, stderr=subprocess.PIPE,
                             text=True) for i in range(2)]
    for run in runs:
        assert run.wait(timeout=300) == 0
        assert run.stderr.read() == ""  # not a word
    np.testing.assert_array_equal(np.load(tmp_path / "0.npy"), np.load(tmp_path / "1.npy"))
    assert len(list((tmp_path / "cache").glob(f"*{BLOB_SUFFIX}"))) == 1
    assert not list((tmp_path / "cache").glob(".*.tmp"))  # no temporary left behind
