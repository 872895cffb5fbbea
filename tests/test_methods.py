"""stereo_cli.methods: each --method behind one interface, and what each refuses."""
import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from stereo_cli.cli import main
from stereo_cli.errors import InputError, ModelError
from stereo_cli.io.files import read_disparity, read_image_rgb
from stereo_cli.methods import EDGE_PASSES, METHODS, REFINER_SGBM_SETTING, ClassicalMethod, FusedMethod, method_for
from stereo_cli.methods.options import ModelOptions
from stereo_cli.methods.edges import snapped_to_image_edges
from stereo_cli.methods.classical import (SgbmSetting, classical_matches, disparity_range,
                                          fitting_range)
from stereo_cli.methods.fusion import fused_disparity
from stereo_cli.methods.sgbm_fused import SURFACE_CELL_PX
from stereo_cli.methods.surfaces import surfaces_fitted
from stereo_cli.network.session import StereoModel, bundled_model_path
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT


@pytest.fixture(scope="module")
def network():
    return StereoModel(bundled_model_path(1), runtime="onnxruntime", threads=1)


@pytest.fixture(scope="module")
def desk():
    return read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)


def test_fitting_range_by_hand():
    assert fitting_range(96, 640) == 96
    assert fitting_range(96, 90) == 80  # the largest multiple of 16 below 90
    assert fitting_range(32, 33) == 32
    with pytest.raises(InputError, match="image is 16 px wide"):
        fitting_range(16, 16)


def test_the_fused_method_is_the_rule_over_the_networks_own_range(network, desk):
    left, right = desk
    fused = FusedMethod(network, edge_passes=0, surface_cell_px=None).predict(left, right)
    network_px = network.predict(left, right)
    classical = classical_matches(left, right, disparity_range(network_px))
    np.testing.assert_array_equal(fused, fused_disparity(classical, network_px))
    assert fused.shape == (480, 640) and fused.dtype == np.float32
    kept = classical.kept
    assert 0.5 < kept.mean() < 1  # SGBM keeps most of the desk, not all
    np.testing.assert_array_equal(fused[kept], classical.disparity_px[kept])
    # the default then moves the map's depth edges onto the image's (EDGE_PASSES passes),
    # then fits its surfaces (over cells of SURFACE_CELL_PX)
    assert EDGE_PASSES == 1 and SURFACE_CELL_PX == 24
    snapped = snapped_to_image_edges(left, fused)
    np.testing.assert_array_equal(FusedMethod(network, surface_cell_px=None).predict(
        left, right), snapped)
    np.testing.assert_array_equal(FusedMethod(network).predict(left, right),
                                  surfaces_fitted(left, snapped, kept, 24))
    np.testing.assert_array_equal(FusedMethod(network, surface_cell_px=16).predict(
        left, right), surfaces_fitted(left, snapped, kept, 16))


def test_the_fused_method_runs_sgbm_in_the_setting_it_is_given(network, desk):
    left, right = desk
    other = SgbmSetting(3, "3-way", 4, 16, 5, 0)
    fused = FusedMethod(network, edge_passes=0, sgbm_setting=other,
                        surface_cell_px=None).predict(left, right)
    network_px = network.predict(left, right)
    classical = classical_matches(left, right, disparity_range(network_px), other)
    np.testing.assert_array_equal(fused, fused_disparity(classical, network_px))
    assert not np.array_equal(fused, FusedMethod(network, edge_passes=0, surface_cell_px=None)
                              .predict(left, right))
    sgbm = ClassicalMethod(SgbmSetting(5, "HH", 8, 32, 10, 100))
    sgbm.predict(left, right)
    assert sgbm.describe().startswith("OpenCV SGBM (HH, searched 0-")


def test_the_refiner_starts_from_the_fused_map_without_the_edge_step(network, desk):
    from stereo_cli.methods import RefinedMethod
    from stereo_cli.network.session import bundled_models_dir

    refiner = StereoModel(str(bundled_models_dir() / "fused-refiner-eighth-i1.onnx"),
                          runtime="onnxruntime", threads=1, method="sgbm-refined")
    left, right = desk
    initial = RefinedMethod(refiner, network).refiner_inputs(left, right, None, None)[2]
    # SGBM as the refiner was trained with it, whatever the product's setting becomes
    assert REFINER_SGBM_SETTING == SgbmSetting(5, "3-way", 8, 32, 10, 100)
    np.testing.assert_array_equal(initial, FusedMethod(network, edge_passes=0,
                                                       sgbm_setting=REFINER_SGBM_SETTING,
                                                       surface_cell_px=None)
                                  .fused(left, right)[0])


def test_sgbm_runs_at_full_size_whatever_the_memory_cap():
    assert ClassicalMethod().run_scale(4000, 6000, None, 10_000_000) == 1.0


def test_a_refiner_of_the_fused_map_refuses_to_run_without_the_network():
    from stereo_cli.methods import RefinedMethod

    refiner = StereoModel(bundled_model_path(1, method="sgbm-refined"), runtime="onnxruntime",
                          method="sgbm-refined")
    with pytest.raises(ModelError, match="refines sgbm-fused's map, which needs the "
                                         "network's graph$"):
        RefinedMethod(refiner, None)


def test_the_refined_signals_carry_sgbm_s_own_mask(desk):
    from stereo_cli.confidence.features import sgbm_features

    method = ModelOptions(method="sgbm-refined", runtime="onnxruntime", threads=1).load()
    left, right = (cv2.resize(view, (320, 240), interpolation=cv2.INTER_AREA) for view in desk)
    kept = method.refiner_inputs(left, right, None, None)[3] > 0
    assert 0.3 < kept.mean() < 1  # SGBM leaves holes on the desk
    _, signals = method.estimate(left, right)
    for name, expected in sgbm_features(kept).items():
        np.testing.assert_array_equal(signals[name], expected, err_msg=name)


def test_the_fused_signals_with_the_left_right_check(network, desk):
    left, right = desk
    disparity, signals = FusedMethod(network).estimate(left, right, lr_check=True)
    assert disparity.shape == (480, 640) and "lr_difference" in signals
    difference = signals["lr_difference"]
    assert np.isfinite(difference).all() and difference.min() >= 0 and difference.max() > 0


@pytest.mark.parametrize("method", ["sgbm-fused", "sgbm-refined"])
def test_with_the_left_right_check_the_estimate_is_the_checked_prediction(method, desk):
    """estimate(lr_check=True) gives predict(lr_check=True)'s map: each view run once."""
    runner = ModelOptions(method=method, runtime="onnxruntime", threads=1).load()
    left, right = (cv2.resize(view, (320, 240), interpolation=cv2.INTER_AREA) for view in desk)
    disparity, signals = runner.estimate(left, right, lr_check=True)
    np.testing.assert_array_equal(disparity, runner.predict(left, right, lr_check=True))
    assert "lr_difference" in signals


def test_lr_check_runs_the_whole_method_on_both_views(network, desk):
    left, right = desk
    plain = FusedMethod(network).predict(left, right)
    checked = FusedMethod(network).predict(left, right, lr_check=True)
    changed = np.mean(np.abs(checked - plain) > 1e-3)
    assert 0 < changed < 0.5


def test_sgbm_alone_searches_the_range_its_coarse_pass_finds(desk):
    left, right = desk
    disparity = ClassicalMethod().predict(left, right)
    assert disparity.shape == (480, 640) and np.isfinite(disparity).all()
    narrow = ClassicalMethod().predict(left, right, max_disp=16)
    assert narrow.max() < 16 <= disparity.max()


def test_each_method_has_its_object_and_its_description(network):
    assert method_for("iresnet", network) is network
    assert method_for("sgbm", None).describe() == "OpenCV SGBM (3-way)"
    assert method_for("sgbm-fused", network).describe() == \
        "sgbm-fused: OpenCV SGBM + iresnet-eighth-i1.onnx (eighth, i1, fp32, onnxruntime)"
    assert set(METHODS) == {"iresnet", "sgbm", "sgbm-fused", "sgbm-refined"}
    with pytest.raises(InputError, match="unknown method 'bm'"):
        method_for("bm", network)


@pytest.mark.parametrize("method, too_small", [
    ("sgbm", "image is 64x6: too small for SGBM's 3x3 block"),
    ("sgbm-fused", "image is 64x6; the model needs at least 16x16"),
    ("iresnet", "image is 64x6; the model needs at least 16x16"),
    ("sgbm-refined", "image is 64x6; the model needs at least 16x16")])
def test_each_method_checks_a_pair_before_running_it(method, too_small):
    """What the video command asks before it writes anything."""
    runner = ModelOptions(method=method, runtime="onnxruntime").load()
    views = np.zeros((48, 64, 3), np.float32)
    runner.check_pair(views, views)
    with pytest.raises(InputError, match="left is 64x48 but right is 64x40"):
        runner.check_pair(views, views[:40])
    with pytest.raises(InputError, match=too_small):
        runner.check_pair(views[:6], views[:6])


def test_sgbm_takes_no_graph():
    with pytest.raises(ModelError, match="--method sgbm runs no graph: leave out --model"):
        ModelOptions(method="sgbm", model_path="models/iresnet-eighth-i2.onnx").load()
    assert isinstance(ModelOptions(method="sgbm").load(), ClassicalMethod)


def run(args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_bad_input_for_a_method_is_one_line_and_writes_nothing(tmp_path):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.png", "--method", "sgbm",
                  "--model", bundled_model_path(2)])
    assert result.exit_code == 1
    assert result.output == "Error: --method sgbm runs no graph: leave out --model\n"
    narrow = [cv2.imread(str(path))[:, :16] for path in (SAMPLE_LEFT, SAMPLE_RIGHT)]
    for side, image in zip(("l", "r"), narrow):
        cv2.imwrite(str(tmp_path / f"{side}.png"), image)
    for method in ("sgbm", "sgbm-fused"):
        result = run([tmp_path / "l.png", tmp_path / "r.png", "-o", tmp_path / "d.png",
                      "--method", method])
        assert result.exit_code == 1
        assert result.output == "Error: image is 16 px wide: SGBM needs more than 16\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["l.png", "r.png"]


@pytest.mark.parametrize("method", METHODS)
def test_every_method_writes_every_output(method, tmp_path):
    result = run([SAMPLE_LEFT, SAMPLE_RIGHT, "-o", tmp_path / "d.pfm", "--method", method,
                  "--focal", "400", "--baseline", "0.1", "--depth", tmp_path / "z.npy",
                  "--points", tmp_path / "p.ply", "--runtime", "onnxruntime", "--iters", "1"])
    assert result.exit_code == 0, result.output
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["d.pfm", "d_color.png", "p.ply", "z.npy"]
    disparity = read_disparity(tmp_path / "d.pfm")
    depth = np.load(tmp_path / "z.npy")
    positive = disparity > 0
    assert positive.mean() > 0.9
    np.testing.assert_allclose(depth[positive], 40.0 / disparity[positive], rtol=1e-5)


def test_batch_and_kitti_take_every_method_without_a_graph(tmp_path):
    from tests.test_batch import SCENES, make_scene
    from tests.test_kitti import fake_testing_tree

    for name in SCENES[:3]:
        make_scene(tmp_path / "in", name)
    result = run(["batch", tmp_path / "in", "-o", tmp_path / "out", "--method", "sgbm",
                  "--depth", "--focal", "100", "--baseline", "0.1", "--shard", "1/1"])
    assert result.exit_code == 0, result.output
    assert "[OpenCV SGBM (3-way, searched 0-" in result.output  # the last pair's range
    for name in SCENES[:3]:
        assert (tmp_path / "out" / name / "desk.png").is_file()
        assert (tmp_path / "out" / name / "desk_depth.png").is_file()
    testing = fake_testing_tree(tmp_path / "testing", "2012")
    result = run(["kitti", testing, "--benchmark", "2012", "-o", tmp_path / "sub.zip",
                  "--method", "sgbm"])
    assert result.exit_code == 0, result.output
    assert run(["kitti", "--check", tmp_path / "sub.zip", "--benchmark", "2012",
                testing]).exit_code == 0


def test_every_method_offers_the_interface_the_front_door_names():
    """Each method class (and the network's StereoModel, which is `iresnet`) has every
    method of stereo_cli.methods.Method, taking its parameters in its order."""
    import inspect

    from stereo_cli.methods import ClassicalMethod, FusedMethod, Method, RefinedMethod
    from stereo_cli.network.session import StereoModel

    wanted = {name: list(inspect.signature(getattr(Method, name)).parameters)
              for name in ("describe", "check_pair", "run_scale", "predict", "estimate",
                           "confidence_model")}
    for cls in (ClassicalMethod, FusedMethod, RefinedMethod, StereoModel):
        for name, parameters in wanted.items():
            offered = list(inspect.signature(getattr(cls, name)).parameters)
            assert offered[:len(parameters)] == parameters, (cls.__name__, name, offered)
        assert hasattr(cls, "runtime"), cls.__name__
