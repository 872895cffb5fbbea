"""export/confidence_fit.py: the fit's choices and the files it writes (issue 37)."""
import json
import shutil
from pathlib import Path

import numpy as np
import onnx
import pytest

from export.confidence_fit import (ELIMINATION_GAIN, PHOTO_SEED, FIT_FIRST,
                                   backward_elimination, fit_description, fit_directed,
                                   fit_logistic, fit_scenes, gathered, held_confidence_text,
                                   kept_models, main, parse_arguments, shipped_confidence_models,
                                   write_confidence_metadata)
from stereo_cli.confidence.model import METADATA_KEY, ConfidenceModel, models_from_json

MODELS = Path(__file__).resolve().parent.parent / "models"


def test_the_bias_is_not_penalised():
    rng = np.random.default_rng(0)
    features = rng.normal(size=(4000, 2))  # two signals that say nothing
    labels = rng.random(4000) < 0.9
    weights, bias = fit_logistic(features, labels, l2=10.0)
    # a heavy penalty takes the weights to 0, and the bias is then the labels' log-odds
    assert np.abs(weights).max() < 1e-2
    share = labels.mean()
    assert bias == pytest.approx(np.log(share / (1 - share)), abs=1e-3)


def test_the_signal_most_against_its_direction_is_dropped_first():
    rng = np.random.default_rng(1)
    z1, z2 = rng.normal(size=(2, 20000))
    first, second = z1 - z2, z2  # second is against its direction only beside first
    labels = rng.random(20000) < 1 / (1 + np.exp(-(2 * first + 0.5 * second)))
    weights, _ = fit_directed(np.stack([first, second], 1), labels, ["a", "b"],
                              {"a": -1, "b": -1})
    # a (weight about +2) breaks its direction most and goes; b alone then weighs < 0
    assert weights[0] == 0 and weights[1] < -0.2


def test_a_signal_without_a_direction_is_never_dropped():
    rng = np.random.default_rng(2)
    signal = rng.normal(size=5000)
    labels = rng.random(5000) < 1 / (1 + np.exp(-signal))
    weights, _ = fit_directed(signal[:, None], labels, ["free"], {})
    assert weights[0] == pytest.approx(1.0, abs=0.15)


class OneSignalMethod:
    """A method whose only signal numbers each pixel (so that a sample's pixels show)."""

    def estimate(self, left, right, max_disp=None, lr_check=False, max_memory_bytes=None):
        height, width = left.shape[:2]
        return (np.zeros((height, width), np.float32),
                {"index": np.arange(height * width, dtype=np.float32).reshape(height, width)})


class Scene:
    def __init__(self, height=20, width=30):
        rng = np.random.default_rng(height)
        self.left = self.right = (rng.random((height, width, 3)) * 255).astype(np.float32)
        self.disparity_px = np.ones((height, width), np.float32)


def test_a_sample_draws_each_pixel_at_most_once():
    names, columns, errors = gathered(OneSignalMethod(), [Scene(), Scene()], False, 500)
    index = columns[:, names.index("index")]
    assert len(index) == 1000 and len(np.unique(index[:500])) == 500
    assert np.allclose(errors, 1.0)  # |0 - 1| everywhere


def test_the_shipped_models_say_they_were_fitted_for_the_shipped_graph(tmp_path):
    found = json.loads(shipped_confidence_models("iresnet-eighth-i2.onnx"))
    assert set(found) >= {"iresnet", "sgbm-fused"}
    assert all(m["fitted_on"].endswith("for the shipped iresnet-eighth-i2.onnx")
               for m in found.values())
    assert shipped_confidence_models("no-such-graph.onnx") is None


def test_a_partial_refit_keeps_the_other_methods_models_and_the_graph(tmp_path):
    graph = tmp_path / "iresnet-eighth-i1.onnx"  # its weights file is not needed beside it
    shutil.copy(MODELS / graph.name, graph)
    before = {p.key: p.value for p in onnx.load(str(graph), load_external_data=False)
              .metadata_props}
    kept = kept_models(graph, {"sgbm-fused"})
    assert set(kept) == {"iresnet", "iresnet+lr"}
    new = ConfidenceModel(("kept",), (1.5,), -0.5, 2.0, "a test")
    write_confidence_metadata(graph, {**kept, "sgbm-fused": new})
    loaded = onnx.load(str(graph), load_external_data=False)
    after = {p.key: p.value for p in loaded.metadata_props}
    assert {k: v for k, v in after.items() if k != METADATA_KEY} == \
        {k: v for k, v in before.items() if k != METADATA_KEY}
    models = models_from_json(after[METADATA_KEY], "test")
    assert set(models) == {"iresnet", "iresnet+lr", "sgbm-fused"}
    assert models["sgbm-fused"] == new
    old = models_from_json(before[METADATA_KEY], "test")
    assert models["iresnet"] == old["iresnet"] and models["iresnet+lr"] == old["iresnet+lr"]


def test_kept_models_of_sgbm_s_json_and_of_a_missing_file(tmp_path):
    path = tmp_path / "confidence-sgbm.json"
    shutil.copy(MODELS / path.name, path)
    assert set(kept_models(path, {"iresnet"})) == {"sgbm"}
    assert kept_models(path, {"sgbm"}) == {}
    assert kept_models(tmp_path / "none.json", {"sgbm"}) == {}


def test_the_command_refits_only_the_methods_asked_for(tmp_path, capsys):
    for name in ("confidence-sgbm.json", "iresnet-eighth-i1.onnx"):  # no weights: the
        shutil.copy(MODELS / name, tmp_path / name)  # graphs not refitted are not loaded
    graph_before = (tmp_path / "iresnet-eighth-i1.onnx").read_bytes()
    assert main(["--models-dir", str(tmp_path), "--scenes", "2", "--crop", "64", "128",
                 "--methods", "sgbm"]) == 0
    fitted = json.loads((tmp_path / "confidence-sgbm.json").read_text())
    assert set(fitted) == {"sgbm"}  # SGBM checks both views itself: no sgbm+lr
    assert "64x128" in fitted["sgbm"]["fitted_on"]
    assert (tmp_path / "iresnet-eighth-i1.onnx").read_bytes() == graph_before
    assert "confidence-sgbm.json" in capsys.readouterr().out


def test_a_refit_of_the_refiner_fits_both_variants_in_each_of_its_graphs(tmp_path,
                                                                        monkeypatch):
    monkeypatch.setattr("export.confidence_fit.SELECT_SCENES", 1)  # what is checked: the files
    refiners = [f"fused-refiner-eighth-i{i}.onnx" for i in (1, 2, 3)]
    for name in (*refiners, "fused-refiner-eighth.weights", "iresnet-eighth-i2.onnx",
                 "iresnet-eighth.weights"):
        shutil.copy(MODELS / name, tmp_path / name)
    network_before = (tmp_path / "iresnet-eighth-i2.onnx").read_bytes()
    assert main(["--models-dir", str(tmp_path), "--scenes", "2", "--crop", "64", "128",
                 "--methods", "sgbm-refined"]) == 0
    for name in refiners:
        fitted = json.loads(held_confidence_text(tmp_path / name))
        assert set(fitted) == {"sgbm-refined", "sgbm-refined+lr"}, name
        assert all("2 in all, 64x128" in m["fitted_on"] for m in fitted.values()), name
    assert (tmp_path / "iresnet-eighth-i2.onnx").read_bytes() == network_before


class NoisyMethod:
    """A method that errs by 3 px on a random half of the pixels, with one signal that knows
    where ("kept", +1: high where right) and one that knows nothing ("hole_distance")."""

    def __init__(self):
        self.rng = np.random.default_rng(7)

    def estimate(self, left, right, max_disp=None, lr_check=False, max_memory_bytes=None):
        shape = left.shape[:2]
        wrong = self.rng.random(shape) < 0.5
        disparity = np.where(wrong, 4.0, 1.0).astype(np.float32)  # the truth is 1 px
        return disparity, {"kept": (~wrong).astype(np.float32),
                           "hole_distance": self.rng.random(shape).astype(np.float32)}


def test_the_fitted_model_uses_what_it_did_not_drop():
    from export.confidence_fit import fitted_model

    model, report = fitted_model(NoisyMethod(), [Scene(), Scene(24, 30)], [Scene(22, 28)],
                                 False, "a test")
    assert set(report) == {1.0, 2.0, 3.0, "signals dropped", "ratio"}
    assert "kept" in model.features and model.weights[model.features.index("kept")] > 0
    assert not set(model.features) & set(report["signals dropped"])
    assert 0 not in model.weights  # a signal of weight 0 would be computed for nothing
    assert report["ratio"] <= min(report[t] for t in (1.0, 2.0, 3.0)) + 1e-12  # elimination only helps


def test_the_commands_defaults_are_what_the_shipped_models_were_fitted_on():
    """python -m export.confidence_fit with no options remakes the shipped models: every one
    says it was fitted on the scenes and crop that the command's defaults name."""
    defaults = parse_arguments([])
    expected = fit_description(defaults.scenes, tuple(defaults.crop))
    held = [path for path in sorted(MODELS.iterdir())
            if path.suffix in (".onnx", ".json") and held_confidence_text(path)]
    assert MODELS / "confidence-sgbm.json" in held and len(held) >= 4
    for path in held:
        for key, model in json.loads(held_confidence_text(path)).items():
            assert model["fitted_on"] == expected, f"{path.name} {key}"


def test_backward_elimination_by_hand():
    """Each signal in turn, left out when its absence lowers the ratio by more than
    ELIMINATION_GAIN (0.5 %) of it."""
    ratios = {("a", "b", "c"): 1.0,
              ("b", "c"): 0.99,  # 1 % better without a: a goes
              ("c",): 0.99 * (1 - ELIMINATION_GAIN) + 1e-6,  # b's absence is not enough
              ("b",): 0.5}  # nor c's presence: c goes
    def scored(signals):
        return f"model of {signals}", ratios[tuple(signals)]
    kept, model, ratio = backward_elimination(["a", "b", "c"], scored)
    assert kept == ["b"] and model == "model of ['b']" and ratio == 0.5
    # a ratio known beforehand is not scored again
    assert backward_elimination(["a", "b", "c"], scored, ("given", 1.0))[0] == ["b"]


def test_the_fit_scenes_alternate_procedural_and_photo_scenes():
    from export.data.sources import MixedStereo, parse_source
    from export.data.synthetic import SceneConfig, validation_scene

    crop = (64, 128)
    scenes = fit_scenes(range(4), crop)
    photos = MixedStereo([parse_source("photos")], crop, seed=PHOTO_SEED)
    config = SceneConfig(height=crop[0], width=crop[1])
    expected = [validation_scene(FIT_FIRST, config), photos.sample(1),
                validation_scene(FIT_FIRST + 1, config), photos.sample(3)]
    for ours, theirs in zip(scenes, expected):
        assert np.array_equal(ours.left, theirs.left)
        assert np.array_equal(ours.disparity_px, theirs.disparity_px, equal_nan=True)
