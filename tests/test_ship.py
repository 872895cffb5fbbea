"""export/ship.py: a checkpoint shipped light (no optimiser state, thinned log) still runs as
graphs and still resumes."""
import shutil

import numpy as np
import pytest
import torch

from export.onnx_stamp import stamped_model
from export.ship import share_weights, ship, slim_checkpoint, thinned_rows
from stereo_cli.errors import ModelError
from stereo_cli.network.session import StereoModel
from export.train import train
from stereo_cli.methods.options import ModelOptions
from stereo_cli.io.files import read_image_rgb
from tests.conftest import REPO, SAMPLE_LEFT, SAMPLE_RIGHT


def test_thinning_keeps_every_tenth_step_the_validations_and_the_last_by_hand():
    header = ["step", "loss", "val_epe"]
    rows = [header] + [[str(step), "1.0", "2.5" if step == 13 else ""]
                       for step in range(1, 24)]
    kept = thinned_rows(rows)  # what export.ship ships: one row in ten
    assert kept[0] == header
    assert [row[0] for row in kept[1:]] == ["10", "13", "20", "23"]
    assert thinned_rows([header, ["10", "1", ""]], every=10) == [header, ["10", "1", ""]]


def test_slim_drops_only_the_optimiser():
    checkpoint = {"model": {"w": 1}, "optimizer": {"state": 2}, "recipe": {}, "step": 5}
    assert slim_checkpoint(checkpoint) == {"model": {"w": 1}, "recipe": {}, "step": 5}


def test_a_shipped_refiner_runs_and_resumes(tmp_path):
    run = tmp_path / "run.pt"
    common = ["--preset", "sgbm-refiner-eighth", "--data", "photos", "--crop", "64", "128",
              "--batch", "1", "--workers", "0", "--val-count", "2", "--no-progress",
              "--no-view-differences", "--max-disparity", "32", "--val-every", "2"]
    train([*common, "--init", str(REPO / "models" / "iresnet-eighth.pt"), "--steps", "3",
           "--checkpoint", str(run)])
    written = ship(run, tmp_path / "models", None)
    names = sorted(path.name for path in written)
    assert names == ["sgbm-refiner-eighth-i1.onnx", "sgbm-refiner-eighth-i2.onnx",
                     "sgbm-refiner-eighth-i3.onnx", "sgbm-refiner-eighth-train.csv",
                     "sgbm-refiner-eighth.pt", "sgbm-refiner-eighth.weights"]
    shipped = torch.load(tmp_path / "models" / "sgbm-refiner-eighth.pt", weights_only=False)
    assert "optimizer" not in shipped and shipped["step"] == 3
    lines = (tmp_path / "models" / "sgbm-refiner-eighth-train.csv").read_text().splitlines()
    assert [line.split(",")[0] for line in lines[1:]] == ["2", "3"]  # validations, the last
    method = ModelOptions(method="sgbm-refined", runtime="onnxruntime", model_path=str(
        tmp_path / "models" / "sgbm-refiner-eighth-i2.onnx")).load()
    left, right = read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)
    assert method.predict(left, right).shape == (480, 640)
    state = train([*common, "--resume", str(tmp_path / "models" / "sgbm-refiner-eighth.pt"),
                   "--steps", "5", "--checkpoint", str(tmp_path / "resumed.pt")])
    assert state["step"] == 5


@pytest.mark.parametrize("runtime", ["onnxruntime", "openvino"])
def test_graphs_sharing_one_weights_file_give_what_they_gave(tmp_path, runtime,
                                                           exported_graphs):
    paths = []
    for iterations in (1, 3):
        source = exported_graphs[iterations]  # self-contained, as export_graph writes them
        paths.append(tmp_path / source.name)
        shutil.copy(source, paths[-1])
    weights = tmp_path / "iresnet-eighth.weights"
    share_weights(paths, weights)
    whole = exported_graphs[1].stat().st_size
    assert weights.stat().st_size > 0.9 * whole  # the weights, once
    assert all(path.stat().st_size < 0.1 * whole for path in paths)
    left, right = read_image_rgb(SAMPLE_LEFT)[:96], read_image_rgb(SAMPLE_RIGHT)[:96]
    for path, source in zip(paths, (exported_graphs[1], exported_graphs[3])):
        np.testing.assert_array_equal(
            StereoModel(path, runtime=runtime).predict(left, right),
            StereoModel(source, runtime=runtime).predict(left, right))
    weights.unlink()
    with pytest.raises(ModelError, match="not a loadable ONNX model"):
        StereoModel(paths[0], runtime=runtime)


@pytest.mark.parametrize("differing", [0, 1, 2])
def test_weights_differing_in_one_graph_are_not_shared(tmp_path, differing):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    def graph(path, weight_value):
        weight = numpy_helper.from_array(np.full((64, 64), weight_value, np.float32), "w")
        common = numpy_helper.from_array(np.full((64, 64), 1.0, np.float32), "c")
        nodes = [helper.make_node("Add", ["x", "w"], ["y"]),
                 helper.make_node("Add", ["y", "c"], ["z"])]
        model = stamped_model(helper.make_graph(
            nodes, "g", [helper.make_tensor_value_info("x", TensorProto.FLOAT, [64, 64])],
            [helper.make_tensor_value_info("z", TensorProto.FLOAT, [64, 64])], [weight, common]))
        onnx.save(model, str(path))
        return path
    paths = [graph(tmp_path / f"{name}.onnx", 5.0 if k == differing else 2.0)
             for k, name in enumerate("abc")]  # w differs in one graph
    share_weights(paths, tmp_path / "shared.weights")
    for path in paths:
        external = {t.name for t in onnx.load(str(path), load_external_data=False).graph
                    .initializer if t.data_location == onnx.TensorProto.EXTERNAL}
        assert external == {"c"}
