"""The memory model and the downscale it asks for."""

from stereo_cli.network.memory import (BASE_BYTES, INPUT_BYTES_PER_PIXEL, RUN_BYTES_PER_PIXEL,
                               estimated_bytes, memory_budget, scale_to_fit)


def test_estimate_counts_the_pair_and_the_pixels_the_network_runs_at():
    assert estimated_bytes(100, 200) == BASE_BYTES + (INPUT_BYTES_PER_PIXEL +
                                                      RUN_BYTES_PER_PIXEL) * 20000
    assert estimated_bytes(100, 200, 0.5) == BASE_BYTES + INPUT_BYTES_PER_PIXEL * 20000 + \
        RUN_BYTES_PER_PIXEL * 5000


def test_a_pair_that_fits_runs_at_full_scale_and_one_that_does_not_shrinks_to_fit():
    assert scale_to_fit(480, 640, estimated_bytes(480, 640)) == 1.0
    budget = 4 * 2 ** 30
    scale = scale_to_fit(4000, 6000, budget)  # 24 megapixels
    assert 0.25 < scale < 0.35
    shrunk = estimated_bytes(4000, 6000, scale)
    assert shrunk <= budget < estimated_bytes(4000, 6000)
    assert shrunk > 0.999 * budget  # the largest scale that fits, not just any
    assert scale_to_fit(4000, 6000, estimated_bytes(4000, 6000, 0.0)) == 0.0


def test_budget_is_the_option_else_capped_by_what_is_free(monkeypatch):
    assert memory_budget(3 * 2 ** 30) == 3 * 2 ** 30
    monkeypatch.setattr("stereo_cli.network.memory.available_bytes", lambda: 2 * 2 ** 30)
    assert memory_budget() == int(0.75 * 2 * 2 ** 30)
    monkeypatch.setattr("stereo_cli.network.memory.available_bytes", lambda: 64 * 2 ** 30)
    assert memory_budget() == 4 * 2 ** 30


def test_a_large_pair_runs_downscaled_within_the_budget_and_says_so(tmp_path):
    from click.testing import CliRunner
    import cv2

    from stereo_cli.cli import main
    from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT

    result = CliRunner().invoke(main, [str(SAMPLE_LEFT), str(SAMPLE_RIGHT), "-o",
                                       str(tmp_path / "d.png"), "--max-memory", "0.25"])
    assert result.exit_code == 0, result.output
    # 0.25 GiB: (268.4 MB - 209.7 MB - 140 B x 307,200 px) / (320 B x 307,200 px) = 0.160,
    # scale 0.40
    assert "network run at 0.4x" in result.output
    codes = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
    assert codes.shape == (480, 640)  # the result at the input's size


def test_a_pair_that_cannot_fit_at_all_is_one_line(tmp_path):
    from click.testing import CliRunner

    from stereo_cli.cli import main
    from tests.conftest import SAMPLE_LEFT

    import cv2
    big = cv2.resize(cv2.imread(str(SAMPLE_LEFT)), (3200, 2400))
    cv2.imwrite(str(tmp_path / "l.png"), big)
    # 7.7 MP: 200 MiB + 140 B/px of the pair alone is 1.2 GiB, over a 0.5 GiB budget
    result = CliRunner().invoke(main, [str(tmp_path / "l.png"), str(tmp_path / "l.png"), "-o",
                                       str(tmp_path / "d.png"), "--max-memory", "0.5"])
    assert result.exit_code == 1 and "give --max-memory" in result.output
    assert not (tmp_path / "d.png").exists()
