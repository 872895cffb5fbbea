"""The SGBM refiner (`--method sgbm-refined`): the model's identity start, its mask input,
its loss, its training input (the same SGBM as the command's), its graphs and the command."""
import numpy as np
import pytest
import torch
from click.testing import CliRunner

from export.data.classical import WithClassicalEstimate, classical_tensors
from export.data.sources import SyntheticValidation
from export.losses import refiner_loss
from export.model import PRESETS, IResNet, SgbmRefiner, build_model, count_parameters
from export.onnx_export import (REFINER_INPUTS, export_graph, graph_metadata, graph_name,
                                max_parity_error)
from export.train import train, widen_first_layer
from stereo_cli.cli import main
from stereo_cli.errors import ModelError
from stereo_cli.io.files import read_image_rgb
from stereo_cli.methods import RefinedMethod
from stereo_cli.methods.options import ModelOptions
from stereo_cli.methods.classical import classical_estimate
from stereo_cli.network.session import StereoModel, bundled_model_path
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT


def trained_looking(preset="sgbm-refiner-eighth", seed=0):
    """A refiner whose residual heads are not zero (as after training)."""
    torch.manual_seed(seed)
    model = SgbmRefiner(preset).eval()
    with torch.no_grad():
        for head in (model.drs_net.r_res0, model.drs_net.r_res1, model.drs_net.r_res2):
            head.weight.normal_(0, 0.02)
    return model


def random_inputs(height=64, width=128, seed=0):
    generator = torch.Generator().manual_seed(seed)
    left = torch.rand(1, 3, height, width, generator=generator) * 255
    right = torch.roll(left, -6, dims=3)
    initial = 5 + torch.rand(1, 1, height, width, generator=generator)
    kept = (torch.rand(1, 1, height, width, generator=generator) > 0.3).float()
    return left, right, initial, kept


def test_a_new_refiner_changes_nothing():
    left, right, initial, kept = random_inputs()
    initial[0, 0, 0, :4] = -2.0  # clamped at 0, as every refinement's output
    model = SgbmRefiner()
    for iterations in (1, 2, 3):
        out = model(left, right, initial, kept, iterations)
        assert len(out["refined"]) == iterations
        torch.testing.assert_close(out["refined"][-1][0], initial.clamp(min=0))
    assert build_model("sgbm-refiner-eighth").__class__ is SgbmRefiner
    assert build_model("eighth").__class__ is IResNet


def test_the_mask_is_one_more_input_of_the_first_layer_and_only_there():
    with_mask, without = SgbmRefiner("sgbm-refiner-eighth"), SgbmRefiner(
        "sgbm-refiner-eighth-nomask")
    assert with_mask.drs_net.r_conv0[0].in_channels == \
        without.drs_net.r_conv0[0].in_channels + 1
    counts = count_parameters(with_mask)
    assert counts["total"] - count_parameters(without)["total"] == \
        with_mask.drs_net.r_conv0[0].out_channels * 9
    assert counts["des_net"] == sum(p.numel() for p in with_mask.stem.parameters())
    model = trained_looking()
    left, right, initial, kept = random_inputs()
    assert not torch.equal(model.disparity(left, right, initial, kept),
                           model.disparity(left, right, initial, 1 - kept))
    blind = trained_looking("sgbm-refiner-eighth-nomask")
    torch.testing.assert_close(blind.disparity(left, right, initial, kept),
                               blind.disparity(left, right, initial, 1 - kept))


def test_widening_the_first_layer_keeps_what_it_computed():
    shipped = IResNet("eighth")
    refiner = SgbmRefiner("sgbm-refiner-eighth")
    trained = shipped.drs_net.r_conv0[0].weight.detach()
    assert widen_first_layer(refiner.drs_net.r_conv0[0], trained)
    weight = refiner.drs_net.r_conv0[0].weight
    assert torch.equal(weight[:, :-1], trained) and not weight[:, -1].any()
    assert not widen_first_layer(refiner.drs_net.r_conv0[0], trained[:, :-1])
    assert not widen_first_layer(refiner.drs_net.r_conv0[0], None)


def test_the_loss_counts_only_the_errors_in_reach_by_hand():
    truth = torch.tensor([[[[10.0, 10.0, 10.0, float("nan")]] * 4]])  # (1, 1, 4, 4)
    initial = torch.tensor([[[[9.0, 30.0, 10.0, 10.0]] * 4]])
    refined = initial.clone()
    refined[..., 0] = 10.0  # corrects the pixel in reach
    half = torch.full((1, 1, 2, 2), 10.0)
    quarter = torch.full((1, 1, 1, 1), 10.0)
    outputs = {"initial": [initial], "refined": [[refined, half, quarter]]}
    loss, parts = refiner_loss(outputs, truth, reach_px=16)
    # in reach: columns 0 (error 1) and 2 (error 0); column 1 is 20 px off, column 3 no truth
    assert parts["initial"] == pytest.approx(0.5) and parts["refined"] == 0.0
    assert float(loss) == 0.0
    _, wide = refiner_loss(outputs, truth, reach_px=25)
    assert wide["initial"] == pytest.approx(7.0)  # (1 + 20 + 0) / 3


def test_training_sees_the_very_sgbm_the_command_runs():
    left, right = read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)
    tensors = classical_tensors(torch.from_numpy(left).permute(2, 0, 1),
                                torch.from_numpy(right).permute(2, 0, 1))
    command = classical_estimate(left, right)
    np.testing.assert_array_equal(tensors["initial"][0].numpy(), command.filled())
    np.testing.assert_array_equal(tensors["kept"][0].numpy(), command.kept.astype(np.float32))
    # A scene whose views differ only by the disparity, as an SGBM refiner trains on: most
    # kept matches are right
    item = WithClassicalEstimate(SyntheticValidation(1, (128, 256), 64, photometric=False))[0]
    assert set(item) == {"left", "right", "disparity", "initial", "kept"}
    truth, kept = item["disparity"][0], item["kept"][0] > 0
    close = (item["initial"][0] - truth).abs() <= 1
    assert kept.float().mean() > 0.6 and close[kept & torch.isfinite(truth)].float().mean() > 0.6


@pytest.mark.parametrize("initialiser", ["sgbm", "sgbm-fused"])
def test_each_initialiser_gives_the_estimate_the_command_starts_the_refiner_from(initialiser):
    from stereo_cli.methods import FusedMethod

    dataset = SyntheticValidation(1, (96, 192), 48, photometric=False)
    item = WithClassicalEstimate(dataset, initialiser)[0]
    left, right = (item[k].permute(1, 2, 0).numpy() for k in ("left", "right"))
    if initialiser == "sgbm":
        matches = classical_estimate(left, right)
        expected = matches.filled()
    else:  # the fused map the shipped refiner was trained on, without the edge step
        fused = FusedMethod(StereoModel(runtime="onnxruntime", threads=1), edge_passes=0,
                            surface_cell_px=None)
        expected, matches = fused.fused(left, right)
    np.testing.assert_array_equal(item["initial"][0].numpy(), expected)
    np.testing.assert_array_equal(item["kept"][0].numpy(), matches.kept.astype(np.float32))


def test_a_short_run_from_the_shipped_weights_starts_unchanged_and_learns(tmp_path):
    checkpoint = tmp_path / "refiner.pt"
    args = ["--preset", "sgbm-refiner-eighth", "--init", str(bundled_model_path(2).parent /
                                                             "iresnet-eighth.pt"),
            "--data", "photos", "--crop", "64", "128", "--batch", "2", "--workers", "0",
            "--val-count", "4", "--no-progress", "--lr", "1e-3", "--max-disparity", "48",
            "--no-view-differences",
            "--checkpoint", str(checkpoint), "--val-every", "100"]
    state = train([*args, "--steps", "6"])
    saved = torch.load(checkpoint, weights_only=False)
    assert saved["recipe"]["preset"] == "sgbm-refiner-eighth" and state["step"] == 6
    assert saved["recipe"]["reach_px"] == 16.0 and saved["recipe"]["max_disparity_px"] == 48
    assert saved["recipe"]["view_differences"] is False
    shipped = torch.load(bundled_model_path(2).parent / "iresnet-eighth.pt",
                         weights_only=False)["model"]
    assert torch.equal(saved["model"]["stem.conv1.0.weight"] != 0,
                       shipped["stem.conv1.0.weight"] != 0)
    assert saved["model"]["drs_net.r_res0.weight"].abs().sum() > 0  # the heads learn


@pytest.fixture(scope="module")
def refiner_graphs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("refiner")
    model = trained_looking()
    info = {"recipe": {"preset": "sgbm-refiner-eighth"}, "step": 7}
    return model, {it: export_graph(model, it, folder / graph_name(model, it),
                                    graph_metadata(model, it, info)) for it in (1, 2)}


@pytest.mark.parametrize("size", [(64, 128), (100, 203), (17, 33)])
def test_the_graphs_match_pytorch_at_any_size(refiner_graphs, size):
    model, graphs = refiner_graphs
    assert max_parity_error(model, 2, graphs[2], *size) < 1e-4


def test_a_refiner_graph_says_what_it_needs(refiner_graphs):
    _, graphs = refiner_graphs
    assert graphs[2].name == "sgbm-refiner-eighth-i2.onnx"
    loaded = StereoModel(graphs[2], runtime="onnxruntime", method="sgbm-refined")
    assert loaded.graph.input_names == REFINER_INPUTS
    assert loaded.metadata["stereo_disp.method"] == "sgbm-refined"
    assert loaded.metadata["stereo_disp.initialiser"] == "sgbm"
    assert loaded.iterations == 2
    with pytest.raises(ModelError, match="a graph for --method sgbm-refined, not iresnet$"):
        StereoModel(graphs[2], runtime="onnxruntime")
    with pytest.raises(ModelError, match="a graph for --method iresnet, not sgbm-refined$"):
        StereoModel(bundled_model_path(1), runtime="onnxruntime", method="sgbm-refined")


@pytest.mark.parametrize("runtime", ["onnxruntime", "openvino"])
def test_the_method_is_sgbm_then_the_graph(refiner_graphs, runtime):
    model, graphs = refiner_graphs
    left, right = read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)
    method = ModelOptions(method="sgbm-refined", model_path=str(graphs[1]),
                          runtime=runtime).load()
    assert isinstance(method, RefinedMethod)
    classical = classical_estimate(left, right)
    with torch.no_grad():
        expected = model.disparity(*(torch.from_numpy(np.ascontiguousarray(a)) for a in (
            left.transpose(2, 0, 1)[None], right.transpose(2, 0, 1)[None],
            classical.filled()[None, None], classical.kept[None, None].astype(np.float32))),
            1)[0, 0].numpy()
    np.testing.assert_allclose(method.predict(left, right), expected, atol=1e-3)


def test_the_wrong_graph_for_a_method_is_one_line(refiner_graphs, tmp_path):
    _, graphs = refiner_graphs
    for method, graph, serves in (("iresnet", graphs[1], "sgbm-refined"),
                                  ("sgbm-fused", graphs[1], "sgbm-refined"),
                                  ("sgbm-refined", bundled_model_path(1), "iresnet")):
        result = CliRunner().invoke(main, [str(SAMPLE_LEFT), str(SAMPLE_RIGHT), "-o",
                                           str(tmp_path / "d.png"), "--method", method,
                                           "--model", str(graph)])
        assert result.exit_code == 1
        assert result.output == f"Error: {graph}: a graph for --method {serves}, not " \
                                f"{method.replace('sgbm-fused', 'iresnet')}\n"
    assert list(tmp_path.iterdir()) == []


def test_the_presets_name_their_initialiser():
    assert PRESETS["paper"].initialiser == "des-net" and not PRESETS["paper"].mask_input
    assert PRESETS["sgbm-refiner-eighth"].mask_input
    assert PRESETS["sgbm-refiner-eighth-nomask"].initialiser == "sgbm"


def test_the_shipped_refiner_runs_one_refinement_by_default_over_sgbm_fused():
    method = ModelOptions(method="sgbm-refined", runtime="onnxruntime").load()
    assert method.refiner.path == bundled_model_path(1, method="sgbm-refined")
    assert method.refiner.path.name == "fused-refiner-eighth-i1.onnx"
    assert method.initialiser == "sgbm-fused" and method.fused is not None
    assert ModelOptions(method="sgbm-refined", iterations=3).load().refiner.iterations == 3


def test_the_refined_method_refuses_a_network_graph_given_as_its_refiner():
    from stereo_cli.methods import method_for

    network = StereoModel(bundled_model_path(1), runtime="onnxruntime")
    with pytest.raises(ModelError, match="not a graph for --method sgbm-refined$"):
        method_for("sgbm-refined", network, network)


def test_a_fixed_set_computes_each_estimate_once():
    scenes = WithClassicalEstimate(SyntheticValidation(2, (64, 128), 32, photometric=False),
                                   remember=True)
    first = scenes[1]
    assert set(scenes.remembered) == {1}
    assert scenes[1]["initial"] is first["initial"] and scenes[1]["kept"] is first["kept"]
    assert WithClassicalEstimate(SyntheticValidation(1, (64, 128))).remembered is None
