"""The CLI's onnxruntime session settings change speed, not results."""
import cv2
import numpy as np
import onnxruntime as ort
import pytest

from stereo_cli.io import read_image_rgb
from stereo_cli.session import InputError, ModelOptions, StereoModel, to_nchw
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
