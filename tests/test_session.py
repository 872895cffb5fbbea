"""The model session: settings that change speed, not results; the scale a pair runs at;
what a model and a bad pair say."""
import re

import cv2
import numpy as np
import onnxruntime as ort
import pytest

from stereo_cli.io.files import read_image_rgb
from stereo_cli.errors import ModelError
from stereo_cli.methods.options import ModelOptions
from stereo_cli.network.session import (InputError, StereoModel, bundled_model_path,
                                bundled_models_dir, to_nchw)
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT


def test_session_settings_keep_the_disparities_of_a_plain_session(exported_graphs):
    model = StereoModel(exported_graphs[2])
    plain = ort.InferenceSession(str(exported_graphs[2]), providers=["CPUExecutionProvider"])
    left, right = read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)
    expected = plain.run(None, {"left": to_nchw(left), "right": to_nchw(right)})[0][0, 0]
    actual = model.run(left, right)
    assert actual.shape == left.shape[:2] and actual.std() > 0.01
    assert np.abs(actual - expected).max() < 1e-3


def test_predict_at_scale_runs_the_resized_pair_and_returns_input_pixels(exported_graphs):
    model = StereoModel(exported_graphs[1])
    left, right = read_image_rgb(SAMPLE_LEFT)[:96, :160], read_image_rgb(SAMPLE_RIGHT)[:96, :160]
    double = model.run(cv2.resize(left, (320, 192), interpolation=cv2.INTER_LINEAR),
                       cv2.resize(right, (320, 192), interpolation=cv2.INTER_LINEAR))
    expected = cv2.resize(double, (160, 96), interpolation=cv2.INTER_LINEAR) / 2
    actual = model.predict_at_scale(left, right, 2.0)
    assert actual.shape == (96, 160)
    assert np.abs(actual - expected).max() < 1e-4
    assert np.array_equal(model.predict_at_scale(left, right, 1), model.run(left, right))
    with pytest.raises(InputError, match="smaller than"):
        model.predict_at_scale(left, right, 0.1)


def test_model_options_hand_max_disp_and_the_memory_budget_to_run_scale(exported_graphs):
    model = StereoModel(exported_graphs[2])
    assert ModelOptions().run_scale(model, 96, 160) == 1.0
    twice_the_range = ModelOptions(max_disp=2 * model.max_disparity_px)
    assert twice_the_range.run_scale(model, 96, 160) == 0.5
    two_gb = ModelOptions(max_memory_bytes=2 ** 31)  # a 2000x3000 pair fits 4 GB, not 2
    assert 0.5 < two_gb.run_scale(model, 2000, 3000) < 1
    assert ModelOptions(max_memory_bytes=2 ** 32).run_scale(model, 2000, 3000) == 1.0


def sample_pair(width):
    """The sample pair's top-left 96 rows by `width` columns."""
    return read_image_rgb(SAMPLE_LEFT)[:96, :width], read_image_rgb(SAMPLE_RIGHT)[:96, :width]


@pytest.fixture(scope="module")
def shipped_i1():
    """The shipped i1 graph in onnxruntime, one thread: the fastest real model."""
    return StereoModel(bundled_model_path(1), runtime="onnxruntime", threads=1)


def test_a_shipped_graph_says_what_it_is(shipped_i1):
    assert shipped_i1.describe() == "iresnet-eighth-i1.onnx (eighth, i1, fp32, onnxruntime)"
    assert (shipped_i1.iterations, shipped_i1.max_disparity_px, shipped_i1.min_size) == \
        (1, 160.0, 16)
    assert shipped_i1.precision == "fp32" and shipped_i1.runtime == "onnxruntime"
    assert bundled_model_path(3).name == "iresnet-eighth-i3.onnx"
    assert bundled_model_path().name == "iresnet-eighth-i2.onnx"
    assert bundled_models_dir() == bundled_model_path().parent


def test_models_that_are_not_there_are_named(tmp_path, monkeypatch):
    from stereo_cli.network import session

    monkeypatch.setattr(session, "bundled_models_dir", lambda: tmp_path)
    with pytest.raises(ModelError) as caught:
        bundled_model_path(2, "int8")
    assert str(caught.value) == ("no shipped model for 2 iterations (int8) at "
                                 f"{tmp_path / 'iresnet-eighth-i2-int8.onnx'}")
    with pytest.raises(ModelError, match=f"^{re.escape(str(tmp_path / 'x.onnx'))}: no such "
                                         "model file$"):
        StereoModel(tmp_path / "x.onnx")


def test_pairs_the_model_cannot_take_say_why(shipped_i1):
    grey = np.zeros((20, 30, 3), np.float32)
    with pytest.raises(InputError) as caught:
        shipped_i1.check_pair(grey, grey[:, :29])
    assert str(caught.value) == "left is 30x20 but right is 29x20: a rectified pair has one size"
    shipped_i1.check_pair(grey[:16, :16], grey[:16, :16])  # exactly the smallest size
    for small in (grey[:15, :16], grey[:16, :15]):
        with pytest.raises(InputError) as caught:
            shipped_i1.check_pair(small, small)
        height, width = small.shape[:2]
        assert str(caught.value) == f"image is {width}x{height}; the model needs at least 16x16"


def test_run_scale_by_hand(shipped_i1):
    big = 2 ** 40  # memory is never the limit
    assert shipped_i1.run_scale(96, 160, None, big) == 1.0
    assert shipped_i1.run_scale(96, 160, 160.0, big) == 1.0  # on the range: not scaled
    assert shipped_i1.run_scale(96, 160, 100.0, big) == 1.0
    assert shipped_i1.run_scale(96, 160, 240.0, big) == pytest.approx(2 / 3)
    assert shipped_i1.run_scale(96, 160, 640.0, big) == 0.25
    with pytest.raises(InputError) as caught:  # 20 px high: any downscale goes below 16
        shipped_i1.run_scale(20, 100_000, None, 2 ** 29)
    assert str(caught.value) == ("a 100000x20 pair needs more than 0.5 GB even downscaled; "
                                 "give --max-memory GB")


@pytest.mark.parametrize("scale, size, down", [
    (0.6, (97, 58), cv2.INTER_AREA),     # rounded; area-averaged down (at exactly 0.5 area
    (1.5, (243, 144), cv2.INTER_LINEAR),  # averaging and bilinear give the same pixels)
])
def test_predict_at_scale_by_hand(shipped_i1, scale, size, down):
    """162x96 runs at `size`, resized by `down`; back bilinear, times 162 / its width."""
    left, right = sample_pair(162)
    scaled = shipped_i1.run(cv2.resize(left, size, interpolation=down),
                            cv2.resize(right, size, interpolation=down))
    expected = cv2.resize(scaled, (162, 96), interpolation=cv2.INTER_LINEAR) * (162 / size[0])
    np.testing.assert_allclose(shipped_i1.predict_at_scale(left, right, scale), expected,
                               atol=1e-4)


def test_predict_at_scale_names_the_input_sizes(shipped_i1):
    left, right = sample_pair(162)
    with pytest.raises(InputError, match="^left is 162x96 but right is 161x96"):
        shipped_i1.predict_at_scale(left, right[:, :161], 0.5)
    with pytest.raises(InputError) as caught:
        shipped_i1.predict_at_scale(left, right, 0.1)
    assert str(caught.value) == "scale 0.1 makes the 162x96 pair smaller than 16x16"


def test_predict_runs_at_the_scale_max_disp_asks_for(shipped_i1):
    left, right = sample_pair(160)
    np.testing.assert_array_equal(shipped_i1.predict(left, right, max_disp=320.0),
                                  shipped_i1.predict_at_scale(left, right, 0.5))
    np.testing.assert_array_equal(shipped_i1.predict(left, right), shipped_i1.run(left, right))


def test_model_options_hand_every_setting_to_the_model(shipped_i1):
    left, right = sample_pair(160)
    options = ModelOptions(max_disp=320.0, lr_check=True, max_memory_bytes=2 ** 40,
                           method="iresnet")
    np.testing.assert_array_equal(options.predict(shipped_i1, left, right),
                                  shipped_i1.predict(left, right, 320.0, True, 2 ** 40))
    assert not np.array_equal(options.predict(shipped_i1, left, right),
                              shipped_i1.predict(left, right, 320.0, False, 2 ** 40))
    loaded = ModelOptions(iterations=3, runtime="onnxruntime", threads=1,
                          method="iresnet").load(pairs=1)
    assert loaded.describe() == "iresnet-eighth-i3.onnx (eighth, i3, fp32, onnxruntime)"
    with pytest.raises(ModelError, match=r"^no shipped model for 2 iterations \(int8\)"):
        ModelOptions(precision="int8").load()
    given = ModelOptions(model_path=str(bundled_model_path(1)), iterations=3,
                         runtime="onnxruntime", method="iresnet").load()
    assert given.path == bundled_model_path(1)


def test_to_nchw_by_hand():
    image = np.arange(2 * 3 * 3, dtype=np.float64).reshape(2, 3, 3)  # (H, W, C)
    nchw = to_nchw(image)
    assert nchw.shape == (1, 3, 2, 3) and nchw.dtype == np.float32
    assert nchw.flags["C_CONTIGUOUS"]
    assert nchw[0, 2, 1, 0] == image[1, 0, 2] == 11


def test_the_python_api_reuses_one_model_per_configuration():
    from stereo_cli.methods.options import cached_method

    def loaded(iterations):
        return cached_method(ModelOptions(iterations=iterations, threads=1, method="iresnet",
                                          runtime="onnxruntime", max_disp=9.0).for_loading())
    first = loaded(1)
    assert loaded(1) is first
    assert loaded(2) is not first


def test_a_pair_may_shrink_to_exactly_the_smallest_size(shipped_i1, monkeypatch):
    from stereo_cli.network import session

    monkeypatch.setattr(session, "scale_to_fit", lambda height, width, budget: 0.5)
    assert shipped_i1.run_scale(32, 400) == 0.5  # 32 px high at 0.5: 16, the smallest
    with pytest.raises(InputError, match="^a 400x31 pair needs more than"):
        shipped_i1.run_scale(31, 400)
