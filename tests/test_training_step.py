"""Two training steps in float64 against their stored reference: any change to the losses,
the model or the data path shows here, even one that trains without an error."""
import json

import pytest

from tests.training_reference import DATA_REFERENCE, REFERENCE, STEPS, data_stream, training_steps

# float64 throughout; the data stream renders float32 images, so the last digits can move
# with the CPU's vector unit: far below what any change of code moves
RELATIVE = 1e-6
# the scenes are float32 images from OpenCV's resampling, whose last bits move with the CPU
DATA_RELATIVE = 1e-5


@pytest.fixture(scope="module")
def steps():
    return training_steps()


@pytest.fixture(scope="module")
def reference():
    return json.loads(REFERENCE.read_text())


def test_the_losses_match_the_reference(steps, reference):
    assert len(steps["losses"]) == STEPS
    assert steps["losses"] == pytest.approx(reference["losses"], rel=RELATIVE)
    for ours, theirs in zip(steps["parts"], reference["parts"]):
        assert ours == pytest.approx(theirs, rel=RELATIVE, abs=1e-12)
    # the second step's loss differs from the first: the optimiser moved the weights
    assert steps["losses"][1] != pytest.approx(steps["losses"][0], rel=1e-6)


def same_gradient(ours: list[float], theirs: list[float]) -> bool:
    """Fingerprints (sum, sum of squares, signed sum) equal within RELATIVE: of the sum of
    squares, and of the gradient's norm for the two sums (which may cancel to near 0)."""
    norm = theirs[1] ** 0.5
    return ours[1] == pytest.approx(theirs[1], rel=RELATIVE, abs=1e-30) and \
        all(abs(a - b) <= RELATIVE * norm for a, b in ((ours[0], theirs[0]),
                                                       (ours[2], theirs[2])))


def test_every_gradient_matches_the_reference(steps, reference):
    for step, (ours, theirs) in enumerate(zip(steps["gradients"], reference["gradients"])):
        assert sorted(ours) == sorted(theirs), f"step {step}: other parameters got gradients"
        differing = [name for name in theirs if not same_gradient(ours[name], theirs[name])]
        assert differing == [], f"step {step}: gradients moved in {differing[:5]} ... " \
            "(if meant: python -m tests.training_reference)"


def test_the_data_streams_scenes_match_the_reference():
    """Every rendered scene's left, right and disparity against the reference: a change in a
    texture's, silhouette's or surface's distribution shows even where no test of its own
    looks (if meant: python -m tests.training_reference)."""
    reference = json.loads(DATA_REFERENCE.read_text())
    ours = data_stream()
    assert sorted(ours) == sorted(reference)
    for source, scenes in reference.items():
        assert len(ours[source]) == len(scenes)
        for index, (mine, theirs) in enumerate(zip(ours[source], scenes)):
            for name, values in theirs.items():
                assert mine[name][0] == values[0], f"{source} {index} {name}: other NaNs"
                assert mine[name][1:] == pytest.approx(values[1:], rel=DATA_RELATIVE,
                                                       abs=DATA_RELATIVE * abs(values[2]) ** 0.5), \
                    f"{source} scene {index}: {name} moved"
