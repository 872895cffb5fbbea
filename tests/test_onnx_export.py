import json

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from export.onnx_export import PaddedIResNet, max_parity_error


@pytest.mark.parametrize("iterations", [1, 3])
@pytest.mark.parametrize("size", [(375, 1242), (100, 203), (64, 64)])
def test_onnxruntime_matches_pytorch(small_model, exported_graphs, iterations, size):
    assert max_parity_error(small_model, iterations, exported_graphs[iterations], *size) <= 1e-3


def test_output_is_nontrivial_and_repeatable(exported_graphs):
    session = ort.InferenceSession(str(exported_graphs[2]), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(0)
    left = (rng.random((1, 3, 101, 203)) * 255).astype(np.float32)
    right = np.roll(left, -4, axis=3)
    first = session.run(None, {"left": left, "right": right})[0]
    second = session.run(None, {"left": left, "right": right})[0]
    assert first.shape == (1, 1, 101, 203)
    assert np.array_equal(first, second)
    assert first.min() >= 0 and first.std() > 0.01


@pytest.mark.parametrize("size", [(16, 16), (17, 31), (101, 203)])
def test_any_size_and_batch_gives_the_input_size(exported_graphs, size):
    session = ort.InferenceSession(str(exported_graphs[1]), providers=["CPUExecutionProvider"])
    left = np.full((2, 3, *size), 128, np.float32)
    out = session.run(None, {"left": left, "right": left})[0]
    assert out.shape == (2, 1, *size)


def test_graph_describes_itself(exported_graphs):
    graph = onnx.load(str(exported_graphs[3]))
    meta = {p.key: p.value for p in graph.metadata_props}
    assert meta["stereo_disp.preset"] == "eighth"
    assert meta["stereo_disp.iterations"] == "3"
    assert json.loads(meta["stereo_disp.recipe"])["data"] == ["synthetic"]
    assert "0..255" in meta["stereo_disp.input"]
    assert graph.opset_import[0].version >= 17
    names = [i.name for i in graph.graph.input]
    assert names == ["left", "right"] and graph.graph.output[0].name == "disparity"
    assert [o.name for o in graph.graph.output] == ["disparity", "signals"]


def test_refinement_weights_are_stored_once(exported_graphs):
    i2, i3 = (exported_graphs[k].stat().st_size for k in (2, 3))
    assert abs(i3 - i2) / i2 < 0.05


def test_padding_wrapper_crops_back(small_model):
    left = torch.rand(1, 3, 70, 90) * 255
    with torch.no_grad():
        out = PaddedIResNet(small_model, 1)(left, left)
    assert out.shape == (1, 1, 70, 90)


def graph_outputs(path, left, right):
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["disparity", "signals"], {"left": left, "right": right})


def test_the_signals_output_by_its_definition(exported_graphs):
    rng = np.random.default_rng(1)
    left = (rng.random((1, 3, 96, 160)) * 255).astype(np.float32)
    right = np.roll(left, -6, axis=3)
    one, _ = graph_outputs(exported_graphs[1], left, right)
    two, signals = graph_outputs(exported_graphs[2], left, right)
    meta = {p.key: p.value for p in onnx.load(str(exported_graphs[2])).metadata_props}
    assert meta["stereo_disp.signals"] == "refinement_change_px,feature_error,correlation"
    assert signals.shape == (1, 3, 96, 160)
    # i2's refinement change is how far its second pass moved i1's answer
    np.testing.assert_allclose(signals[0, 0], np.abs(two - one)[0, 0], atol=1e-4)
    assert signals[0, 1].min() >= 0 and signals[0, 1].std() > 0  # a mean of |differences|
    assert -1 - 1e-5 <= signals[0, 2].min() and signals[0, 2].max() <= 1 + 1e-5  # a cosine


def test_the_signals_match_pytorch(small_model, exported_graphs):
    rng = np.random.default_rng(2)
    left = (rng.random((1, 3, 70, 130)) * 255).astype(np.float32)
    right = np.roll(left, -5, axis=3)
    with torch.no_grad():
        expected = PaddedIResNet(small_model, 3, signals=True)(torch.from_numpy(left),
                                                               torch.from_numpy(right))[1]
    _, signals = graph_outputs(exported_graphs[3], left, right)
    np.testing.assert_allclose(signals, expected.numpy(), atol=2e-3)


def test_the_signals_by_hand_from_a_forward_built_by_hand(small_model):
    from export.onnx_export import confidence_signals

    generator = torch.Generator().manual_seed(3)

    def rand(*shape):
        return torch.rand(*shape, generator=generator)
    channels = small_model.drs_net.c_conv1[0].in_channels
    conv1 = rand(2, channels, 8, 12)  # batch 2: the cosine keeps its channel axis per pair
    up_12a, up_12b = rand(2, 5, 16, 24), rand(2, 5, 16, 24)
    before, final = 3 * rand(2, 1, 16, 24), torch.zeros(2, 1, 16, 24)
    outputs = {"stem": {"conv1a": conv1, "conv1b": conv1.clone(), "up_12a": up_12a,
                        "up_12b": up_12b},
               "refined": [[before], [final]], "initial": [rand(2, 1, 16, 24)]}
    with torch.no_grad():
        signals = confidence_signals(small_model, outputs)
    assert signals.shape == (2, 3, 16, 24)
    # at disparity 0 the warp is the identity: the change, the features' mean |difference|,
    # and the cosine of identical features
    torch.testing.assert_close(signals[:, 0:1], before)
    torch.testing.assert_close(signals[:, 1:2], (up_12a - up_12b).abs().mean(1, keepdim=True))
    with torch.no_grad():
        half = small_model.drs_net.c_conv1(conv1)
    squares = (half * half).sum(1, keepdim=True)
    cosine = squares / torch.sqrt(squares * squares + 1e-6)  # 1 where the features are not 0
    expected = torch.nn.functional.interpolate(cosine, size=(16, 24), mode="bilinear",
                                               align_corners=False)
    torch.testing.assert_close(signals[:, 2:3], expected)
    assert (cosine > 0.999).float().mean() > 0.5


def test_graph_names_by_hand(small_model):
    from export.model import SgbmRefiner
    from export.onnx_export import graph_name

    assert graph_name(small_model, 2) == "iresnet-eighth-i2.onnx"
    assert graph_name(SgbmRefiner("fused-refiner-eighth"), 3) == "fused-refiner-eighth-i3.onnx"


def test_the_export_command_writes_i1_to_i3_by_default(small_model, tmp_path, monkeypatch):
    from export import onnx_export

    checkpoint = tmp_path / "small.pt"
    torch.save({"model": small_model.state_dict(), "recipe": {"preset": "eighth"},
                "step": 7}, checkpoint)
    monkeypatch.setattr("sys.argv", ["onnx_export", "--checkpoint", str(checkpoint),
                                     "--out-dir", str(tmp_path / "out")])
    onnx_export.main()
    written = sorted(p.name for p in (tmp_path / "out").iterdir() if p.suffix == ".onnx")
    assert written == [f"iresnet-eighth-i{i}.onnx" for i in (1, 2, 3)]


def test_a_refiner_of_any_size_gives_the_input_size():
    from export.model import SgbmRefiner
    from export.onnx_export import PaddedRefiner

    refiner = SgbmRefiner("fused-refiner-eighth").eval()
    left = torch.rand(1, 3, 70, 130) * 255
    with torch.no_grad():
        out = PaddedRefiner(refiner, 1)(left, left, torch.full((1, 1, 70, 130), 5.0),
                                        torch.ones(1, 1, 70, 130))
    assert out.shape == (1, 1, 70, 130)
