"""stereo_cli.confidence: the sparsification figures, the model, the signals, and the fit."""
import json

import numpy as np
import pytest

from export.confidence_fit import fit_directed, fit_logistic
from stereo_cli.confidence import masked_disparity
from stereo_cli.confidence.features import (HOLE_DISTANCE_CAP_PX, LR_DIFFERENCE_CAP_PX,
                                            box_mean, census, census_cost, gross_difference,
                                            hole_distance, kept_density, local_range,
                                            lr_difference, median_deviation,
                                            photometric_error, texture)
from stereo_cli.confidence.model import ConfidenceModel, models_from_json, sigmoid, variant
from stereo_cli.confidence.sparsification import (area_under, optimal_curve, sparsification,
                                                  sparsification_curve, threshold_oracle)
from stereo_cli.errors import ModelError


def test_sparsification_curve_by_hand():
    errors = np.array([0.0, 1.0, 2.0, 3.0])
    # most confident first: errors 3, 2 (share 0.5: mean 2.5), then all (1.5)
    assert sparsification_curve(errors, [1, 2, 3, 4], (0.5, 1.0)).tolist() == [2.5, 1.5]
    assert sparsification_curve(errors, [4, 3, 2, 1], (0.5, 1.0)).tolist() == [0.5, 1.5]
    assert optimal_curve(errors, (0.25, 0.5, 1.0)).tolist() == [0.0, 0.5, 1.5]
    # a share that is not a whole number of pixels keeps ceil(share x N): 0.3 x 4 -> 2
    assert optimal_curve(errors, (0.3,)).tolist() == [0.5]


def test_ties_are_broken_by_pixel_order_not_by_error():
    curve = sparsification_curve(np.array([5.0, 0.0]), np.zeros(2), (0.5,))
    assert curve.tolist() == [5.0]


def test_area_under_by_hand():
    assert area_under([1.0, 3.0], (0.5, 1.0)) == pytest.approx(2.0)
    assert area_under([2.0, 2.0, 2.0], (0.1, 0.5, 1.0)) == pytest.approx(2.0)  # flat: itself
    # (1 + 2) / 2 * 0.5 + (2 + 4) / 2 * 0.5 = 2.25 over a span of 1
    assert area_under([1.0, 2.0, 4.0], (0.0, 0.5, 1.0)) == pytest.approx(2.25)


def test_the_oracle_is_optimal_and_no_confidence_scores_the_mean():
    rng = np.random.default_rng(0)
    errors = rng.exponential(1.0, 1000)
    oracle = sparsification(errors, -errors)
    assert oracle["ratio"] == pytest.approx(1.0)
    flat = sparsification(errors, np.zeros_like(errors))
    assert flat["curve"][-1] == pytest.approx(errors.mean())
    assert flat["ratio"] > 1.5
    noisy = sparsification(errors, -errors + rng.normal(0, 0.5, errors.size))
    assert 1.0 < noisy["ratio"] < flat["ratio"]


def test_the_threshold_oracle_puts_every_wrong_pixel_last_and_orders_no_others():
    rng = np.random.default_rng(0)
    errors = np.array([0.1, 0.9, 5.0, 0.0, 2.0, 0.5])
    confidence = threshold_oracle(errors, 1.0, rng)
    assert confidence.shape == errors.shape
    assert confidence[[2, 4]].max() < confidence[[0, 1, 3, 5]].min()
    assert np.all((confidence >= 0) & (confidence < 1.001))
    # among the right pixels the order is chance: over many, the kept half's error is the
    # mean of the right ones, not the smallest half's
    many = rng.exponential(0.3, 20000)
    curve = sparsification_curve(many, threshold_oracle(many, 1.0, rng), (0.5,))
    assert curve[0] == pytest.approx(many[many <= 1.0].mean(), rel=0.05)
    assert curve[0] > 1.5 * optimal_curve(many, (0.5,))[0]


def test_confidence_model_by_hand():
    model = ConfidenceModel(("a", "b"), (2.0, -1.0), -1.0, 2.0)
    values = model({"a": np.array([0.0, 1.0, np.nan]), "b": np.array([0.0, 0.0, 0.0])})
    assert values.dtype == np.float32
    np.testing.assert_allclose(values, [1 / (1 + np.e), 1 / (1 + np.exp(-1)), 0.0], rtol=1e-6)
    with pytest.raises(ModelError, match="lacks: b"):
        model({"a": np.zeros(3)})


def test_confidence_model_round_trips_through_json():
    model = ConfidenceModel(("kept", "photometric"), (1.5, -0.25), 0.5, 1.0, "scenes")
    models = models_from_json(json.dumps({"sgbm": json.loads(model.to_json())}), "x")
    assert models["sgbm"] == model
    for text in ("not json", "[1, 2]", '{"sgbm": {"features": ["a"]}}',
                 '{"sgbm": {"features": ["a"], "weights": [], "bias": 0, "target_px": 1}}'):
        with pytest.raises(ModelError):
            models_from_json(text, "x")
    assert variant("sgbm-fused", True) == "sgbm-fused+lr"
    assert variant("iresnet", False) == "iresnet"


def test_sigmoid_saturates_without_overflow():
    with np.errstate(over="raise"):
        values = sigmoid(np.array([-1000.0, 0.0, 1000.0]))
    np.testing.assert_allclose(values, [0.0, 0.5, 1.0])


def test_masked_disparity_invalidates_exactly_the_pixels_below():
    disparity = np.array([[1.0, 2.0, 3.0]], np.float32)
    confidence = np.array([[0.2, 0.5, 0.7]], np.float32)
    masked = masked_disparity(disparity, confidence, 0.5)
    assert np.isnan(masked[0, 0]) and masked[0, 1:].tolist() == [2.0, 3.0]
    assert masked_disparity(disparity, confidence, None) is disparity
    assert np.isfinite(masked_disparity(disparity, confidence, 0.0)).all()


def test_box_mean_and_texture_by_hand():
    image = np.zeros((5, 5), np.float32)
    image[2, 2] = 25.0
    assert box_mean(image)[2, 2] == pytest.approx(1.0)  # 25 over the 25 pixels of 5x5
    flat = texture(np.full((8, 8), 100.0, np.float32))
    assert np.allclose(flat, 0.0)
    ramp = texture(np.tile(np.arange(8, dtype=np.float32) * 3, (8, 1)))
    assert ramp[4, 3] == pytest.approx(np.log1p(3.0))  # |gradient| 3 everywhere inside


def test_local_range_and_median_deviation_by_hand():
    step = np.zeros((9, 9), np.float32)
    step[:, 5:] = 10.0
    spread = local_range(step)
    assert spread[4, 0] == 0.0 and spread[4, 4] == pytest.approx(np.log1p(10.0))
    spike = np.full((9, 9), 3.0, np.float32)
    spike[4, 4] = 13.0
    deviation = median_deviation(spike)
    assert deviation[4, 4] == pytest.approx(np.log1p(10.0)) and deviation[0, 0] == 0.0


def test_hole_distance_and_kept_density_by_hand():
    assert hole_distance(np.ones((4, 4), bool)).tolist() == np.ones((4, 4)).tolist()
    kept = np.ones((40, 40), bool)
    kept[20, 20] = False
    distance = hole_distance(kept)
    assert distance[20, 20] == 0.0
    assert distance[20, 21] == pytest.approx(1 / 16)  # capped at 16 px, as the shipped
    assert HOLE_DISTANCE_CAP_PX == 16.0  # models were fitted (a new cap: fit them again)
    assert distance[0, 0] == 1.0  # beyond the cap
    density = kept_density(kept)
    assert density[20, 20] == pytest.approx(1 - 1 / 225) and density[0, 0] == 1.0


def test_gross_difference_by_hand():
    a = np.array([[0.0, 1.0, 10.0, 5.0]], np.float32)
    b = np.array([[0.0, 2.5, 6.0, 8.0]], np.float32)
    # |a - b| = 0, 1.5, 4, 3: nothing within the 2 px margin, log(1 + the rest) beyond it
    assert gross_difference(a, b, 2.0) == pytest.approx(np.log1p([[0, 0, 2, 1]]))
    assert gross_difference(a, b, 0.0) == pytest.approx(np.log1p([[0, 1.5, 4, 3]]))
    assert gross_difference(a, b).dtype == np.float32


def test_lr_difference_by_hand():
    left = np.full((2, 6), 2.0, np.float32)
    right = np.full((2, 6), 2.0, np.float32)
    right[:, 1] = 5.0  # what left pixel 3 (3 - 2 = 1) meets
    difference = lr_difference(left, right)
    assert difference[0, 3] == pytest.approx(np.log1p(3.0))
    assert difference[0, 4] == 0.0
    assert difference[0, 0] == pytest.approx(np.log1p(LR_DIFFERENCE_CAP_PX))  # x - d < 0


def test_photometric_error_is_zero_at_the_true_shift_and_flags_outside():
    rng = np.random.default_rng(1)
    right = rng.uniform(0, 255, (16, 32)).astype(np.float32)
    left = np.zeros_like(right)
    left[:, 4:] = right[:, :-4]  # true disparity 4 px
    error, outside = photometric_error(left, right, np.full(left.shape, 4.0, np.float32))
    wrong, _ = photometric_error(left, right, np.full(left.shape, 7.0, np.float32))
    inner = (slice(3, -3), slice(10, -3))
    assert np.all(error[inner] < wrong[inner])
    assert outside[:, :4].all() and not outside[:, 4:].any()


def test_fit_logistic_recovers_known_weights():
    rng = np.random.default_rng(2)
    features = rng.normal(0, 1, (40000, 2)) * [1.0, 3.0] + [0.0, 5.0]
    logit = 2.0 * features[:, 0] - 0.5 * features[:, 1] + 1.0
    labels = rng.uniform(size=len(logit)) < 1 / (1 + np.exp(-logit))
    weights, bias = fit_logistic(features, labels)
    np.testing.assert_allclose(weights, [2.0, -0.5], atol=0.08)
    assert bias == pytest.approx(1.0, abs=0.25)


def test_fit_directed_drops_a_signal_against_its_direction():
    rng = np.random.default_rng(3)
    good = rng.normal(0, 1, 20000)
    labels = rng.uniform(size=good.size) < 1 / (1 + np.exp(-2 * good))
    features = np.stack([good, good + rng.normal(0, 0.1, good.size)], axis=1)
    # the second signal says the same, but is declared to lower the confidence
    weights, _ = fit_directed(features, labels, ["a", "b"], {"a": +1, "b": -1})
    assert weights[1] == 0.0 and weights[0] > 1.5


def test_census_by_hand():
    image = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], np.float32)
    # the centre 5: neighbours 1, 2, 3, 4 (bits 0-3) are darker, 6, 7, 8, 9 are not
    assert census(image)[1, 1] == 0b00001111
    assert census(np.full((3, 3), 7.0, np.float32)).max() == 0  # nothing darker
    corner = census(image)[0, 0]  # edges replicated: (-1, *) and (*, -1) read 1 itself
    assert corner == 0
    # each bit reads its own neighbour: only (-1, 0) and (1, 0) are darker than 5 here
    lone = np.array([[9, 2, 9], [9, 5, 9], [9, 2, 9]], np.float32)
    assert census(lone)[1, 1] == (1 << 1) | (1 << 6)


def test_the_shipped_confidence_models_follow_the_signals_directions():
    from stereo_cli.confidence.features import DIRECTIONS
    from stereo_cli.network.session import StereoModel, bundled_model_path

    graph = StereoModel(bundled_model_path(2), runtime="onnxruntime", threads=1)
    for variant_name in ("iresnet", "sgbm-fused", "sgbm-fused+lr"):
        model = graph.confidence_model(variant_name.endswith("+lr"),
                                       variant_name.split("+")[0])
        for name, weight in zip(model.features, model.weights):
            # a signal with a direction (+1: higher means more likely right) never weighs
            # against it
            assert DIRECTIONS.get(name, 0) * weight >= 0, (variant_name, name, weight)
        assert any(DIRECTIONS.get(name, 0) for name in model.features)


def test_census_cost_is_zero_at_the_true_shift_and_ignores_gain():
    rng = np.random.default_rng(4)
    right = rng.uniform(0, 255, (20, 40)).astype(np.float32)
    left = np.zeros_like(right)
    left[:, 5:] = right[:, :-5]
    at_truth = census_cost(left, right * 0.7 + 20, np.full(left.shape, 5.0, np.float32))
    wrong = census_cost(left, right, np.full(left.shape, 9.0, np.float32))
    inner = (slice(3, -3), slice(12, -3))
    assert np.allclose(at_truth[inner], 0.0) and wrong[inner].mean() > 2


def test_image_features_are_what_was_asked_for():
    from stereo_cli.confidence.features import image_features, local_range, median_deviation

    rng = np.random.default_rng(8)
    left = right = (rng.random((20, 30, 3)) * 255).astype(np.float32)
    disparity = (rng.random((20, 30)) * 5).astype(np.float32)
    found = image_features(left, right, disparity, ("local_range", "median_deviation"))
    assert set(found) == {"local_range", "median_deviation"}
    assert np.array_equal(found["local_range"], local_range(disparity))
    assert np.array_equal(found["median_deviation"], median_deviation(disparity))


def test_network_signals_are_logged_but_the_correlation():
    from stereo_cli.confidence.features import network_features

    signals = np.array([[[3.0]], [[1.0]], [[-0.5]]], np.float32)
    found = network_features(signals, ("refinement_change_px", "feature_error", "correlation"))
    assert found["refinement_change_px"][0, 0] == pytest.approx(np.log(4.0))
    assert found["feature_error"][0, 0] == pytest.approx(np.log(2.0))
    assert found["correlation"][0, 0] == -0.5


def test_a_model_of_one_signal():
    model = ConfidenceModel(("kept",), (2.0,), -1.0, 1.0)
    confidence = model({"kept": np.array([[0.0, 1.0]], np.float32)})
    expected = [1 / (1 + np.exp(1.0)), 1 / (1 + np.exp(-1.0))]
    assert confidence[0].tolist() == pytest.approx(expected, rel=1e-6)
