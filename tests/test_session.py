"""The CLI's onnxruntime session settings change speed, not results."""
import numpy as np
import onnxruntime as ort

from stereo_cli.io import read_image_rgb
from stereo_cli.session import StereoModel, to_nchw
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT


def test_session_settings_keep_the_disparities_of_a_plain_session(exported_graphs):
    model = StereoModel(exported_graphs[2])
    plain = ort.InferenceSession(str(exported_graphs[2]), providers=["CPUExecutionProvider"])
    left, right = read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)
    expected = plain.run(None, {"left": to_nchw(left), "right": to_nchw(right)})[0][0, 0]
    actual = model.run(left, right)
    assert actual.shape == left.shape[:2] and actual.std() > 0.01
    assert np.abs(actual - expected).max() < 1e-3
