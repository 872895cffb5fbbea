"""--quality (stereo_cli.methods.quality): each preset reaches sgbm-fused's steps and its
network, the network at a lower resolution is the pair run downscaled, a preset with a
method it is no setting of is refused in one line, and bench.quality's rule picks as its
docstring says."""
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from bench.quality import best_choice, fast_choice, grid, retime_candidates
from stereo_cli.cli import main
from stereo_cli.errors import InputError
from stereo_cli.io.files import read_image_rgb
from stereo_cli.methods import FusedMethod
from stereo_cli.methods.options import ModelOptions
from stereo_cli.methods.quality import DEFAULT_QUALITY, QUALITIES, QualitySetting, quality_setting
from stereo_cli.methods.sgbm_fused import EDGE_PASSES, SURFACE_CELL_PX
from stereo_cli.network.session import DEFAULT_ITERATIONS, StereoModel
from tests.conftest import SAMPLE_LEFT, SAMPLE_RIGHT

RECORDS = Path(__file__).parents[1] / "bench" / "records"  # bench.quality's recorded rows


@pytest.fixture(scope="module")
def desk():
    return read_image_rgb(SAMPLE_LEFT), read_image_rgb(SAMPLE_RIGHT)


def test_the_default_preset_is_sgbm_fused_as_it_is():
    assert QUALITIES[DEFAULT_QUALITY] == QualitySetting(1.0, DEFAULT_ITERATIONS, EDGE_PASSES,
                                                        SURFACE_CELL_PX)
    method = ModelOptions(runtime="onnxruntime").load()
    assert isinstance(method, FusedMethod)
    assert (method.edge_passes, method.surface_cell_px) == (EDGE_PASSES, SURFACE_CELL_PX)
    assert (method.network.iterations, method.network.resolution) == (DEFAULT_ITERATIONS, 1.0)


@pytest.mark.parametrize("quality", sorted(QUALITIES))
def test_each_preset_reaches_the_steps_and_the_network(quality):
    setting = QUALITIES[quality]
    method = ModelOptions(quality=quality, runtime="onnxruntime").load()
    assert (method.edge_passes, method.surface_cell_px) == (setting.edge_passes,
                                                            setting.surface_cell_px)
    assert method.network.iterations == setting.iterations
    assert method.network.resolution == setting.network_resolution
    # --iters still says how many refinements the network runs
    assert ModelOptions(quality=quality, iterations=3,
                        runtime="onnxruntime").load().network.iterations == 3


def test_the_presets_are_the_rule_s_choices_from_the_recorded_table():
    # bench.quality's second scoring, 2026-12-22 (docs/experiments.md, "The quality
    # presets"): a few of its rows, as (setting, synthetic bad-2, OAK-D error, motorcycle EPE,
    # bad-2, x SGBM-128); the times of the settings that clear fast's bars (and the
    # default's) are the retime's (`bench.quality --retime ... --timing 30`, sixth session),
    # the others the scoring's own
    recorded = [(QUALITIES[DEFAULT_QUALITY], 7.342, 5.5043, 1.2505, 8.235, 5.54),
                (QualitySetting(0.5, 1, 0, None), 8.623, 5.6147, 1.3698, 9.456, 1.779),
                (QualitySetting(0.5, 2, 1, 16), 7.743, 5.6661, 1.3250, 8.630, 2.590),
                (QualitySetting(0.625, 2, 1, None), 7.677, 5.6468, 1.3029, 8.491, 2.87),
                (QualitySetting(0.625, 2, 1, 16), 7.463, 5.6393, 1.2961, 8.436, 3.22),
                (QualitySetting(0.75, 2, 1, 16), 7.386, 5.5523, 1.2858, 8.466, 3.98),
                (QualitySetting(0.75, 2, 1, None), 7.603, 5.5551, 1.2932, 8.525, 3.57),
                (QualitySetting(1.0, 2, 1, 12), 7.484, 5.4960, 1.2452, 8.200, 5.45),
                (QualitySetting(1.0, 2, 2, 16), 7.180, 5.5196, 1.2651, 8.282, 5.67),
                (QualitySetting(1.0, 3, 1, 24), 7.388, 5.5326, 1.2516, 7.960, 5.85)]
    rows = [row(setting, bad2, oakd, epe, moto_bad2, 0.075 * times, times)
            for setting, bad2, oakd, epe, moto_bad2, times in recorded]
    sgbm_best, reference = {"epe": 1.5121, "bad2": 8.5576}, {"oakd": 5.6900}
    assert fast_choice(rows, sgbm_best, reference)["setting"] == QUALITIES["fast"]
    # (0.5x misses SGBM at its best's bad-2 by 0.07 points; the surface step costs fast more
    # than the 5 % within which the lower bad-2 would win)
    # best: what lowers the bad-2 (2 edge passes) raises the OAK-D error; what keeps it
    # (12 px) does not lower the bad-2: the default
    assert best_choice(rows)["setting"] == QUALITIES["best"] == QUALITIES[DEFAULT_QUALITY]
    assert QUALITIES["fast"].network_resolution < 1
    assert "network at 0.625x" in QUALITIES["fast"].describe()


def test_best_is_the_third_scoring_s_choice_from_its_recorded_rows():
    # bench.quality --best-only --first-scene 744, ninth session (docs/experiments.md, "best
    # scored again"): the default with its two-grid step and BEST_GRID, as recorded
    with open(RECORDS / "quality-best-2026-12-22-ninth.json") as recorded:
        rows = json.load(recorded)["rows"]
    assert QualitySetting(**rows[0]["quality"]) == QUALITIES[DEFAULT_QUALITY]
    assert best_choice(rows) is rows[0]
    assert QUALITIES["best"] == QUALITIES[DEFAULT_QUALITY]
    # the lowest bad-2 that keeps both proxies: i2, 2 edge passes, 16 px, 0.15 points lower
    closest = next(row for row in rows if QualitySetting(**row["quality"]) ==
                   QualitySetting(1.0, 2, 2, 16))
    assert rows[0]["bad2"] - 0.2 < closest["bad2"] < rows[0]["bad2"]
    assert closest["oakd"] <= rows[0]["oakd"] and closest["boards"] <= rows[0]["boards"]
    # 0.05 points more and it would have been best; a board error above the default's, not
    closest["bad2"] = rows[0]["bad2"] - 0.2
    assert best_choice(rows) is closest
    closest["boards"] = rows[0]["boards"] + 0.001
    assert best_choice(rows) is not closest


def test_a_preset_is_no_setting_of_another_method():
    for method in ("sgbm", "iresnet", "sgbm-refined"):
        with pytest.raises(InputError, match=f"--quality fast is a setting of --method "
                                             f"sgbm-fused, not of {method}"):
            quality_setting("fast", method)
        assert quality_setting(DEFAULT_QUALITY, method) == QUALITIES[DEFAULT_QUALITY]
    with pytest.raises(InputError, match="unknown quality 'max'"):
        quality_setting("max", "sgbm-fused")


def test_the_command_refuses_a_preset_of_another_method_in_one_line(tmp_path):
    out = tmp_path / "d.png"
    result = CliRunner().invoke(main, [str(SAMPLE_LEFT), str(SAMPLE_RIGHT), "-o", str(out),
                                       "--method", "sgbm", "--quality", "best"])
    assert result.exit_code != 0 and not out.exists()
    assert result.output.strip().splitlines() == [
        "Error: --quality best is a setting of --method sgbm-fused, not of sgbm"]


def test_fast_runs_the_network_downscaled_and_says_so(tmp_path, desk):
    out = tmp_path / "d.npy"
    result = CliRunner().invoke(main, [str(SAMPLE_LEFT), str(SAMPLE_RIGHT), "-o", str(out),
                                       "--quality", "fast", "--runtime", "onnxruntime"])
    assert result.exit_code == 0, result.output
    resolution = QUALITIES["fast"].network_resolution
    assert f"network run at {resolution:.3g}x" in result.output
    assert f"at {resolution:g}x" in result.output  # the network's description
    method = ModelOptions(quality="fast", runtime="onnxruntime").load()
    np.testing.assert_array_equal(np.load(out), method.predict(*desk))


def test_a_network_at_a_lower_resolution_is_the_pair_run_downscaled(desk):
    left, right = desk
    full = StereoModel(None, 1, 1, runtime="onnxruntime")
    half = StereoModel(None, 1, 1, runtime="onnxruntime", resolution=0.5)
    np.testing.assert_array_equal(half.predict(left, right),
                                  full.predict_at_scale(left, right, 0.5))
    assert half.run_scale(480, 640) == 0.5 and full.run_scale(480, 640) == 1.0
    # a --max-disp the half-size network covers (320 px at the pair's size) changes nothing;
    # beyond it, the pair runs smaller still
    assert half.run_scale(480, 640, max_disp=320) == 0.5
    assert half.run_scale(480, 640, max_disp=400) == pytest.approx(160 / 400)
    assert full.run_scale(480, 640, max_disp=200) == pytest.approx(160 / 200)
    for resolution in (0.0, -0.5, 1.5):
        with pytest.raises(InputError, match="a fraction in"):
            StereoModel(None, 1, 1, runtime="onnxruntime", resolution=resolution)


def row(setting="s", bad2=10.0, oakd=5.5, moto_epe=1.3, moto_bad2=8.3, seconds=0.5,
        times_sgbm=4.0):
    return {"setting": setting, "bad2": bad2, "oakd": oakd, "moto_epe": moto_epe,
            "moto_bad2": moto_bad2, "seconds": seconds, "times_sgbm": times_sgbm}


SGBM_BEST = {"epe": 1.51, "bad2": 8.56}
REFERENCE = {"oakd": 5.69}


def test_fast_is_the_quickest_that_clears_every_bar():
    default = row("default")
    rows = [default,
            row("quickest but above SGBM at its best", times_sgbm=1.5, moto_bad2=8.60),
            row("quick but EPE above", times_sgbm=1.6, moto_epe=1.52),
            row("quick but OAK-D at the reference", times_sgbm=1.7, oakd=5.69),
            row("clears all", times_sgbm=2.0, bad2=12.0),
            row("clears all, within 5 % and better", times_sgbm=2.09, bad2=11.0),
            row("clears all, beyond 5 %", times_sgbm=2.11, bad2=9.0)]
    assert fast_choice(rows, SGBM_BEST, REFERENCE)["setting"] == \
        "clears all, within 5 % and better"
    assert fast_choice([default, rows[1]], SGBM_BEST, REFERENCE) is default
    # issue 46's 3x is a target, reported: over it, the quickest that clears the bars is fast
    assert fast_choice([default, row("at 3.5x", times_sgbm=3.5)], SGBM_BEST,
                       REFERENCE)["setting"] == "at 3.5x"


def test_best_is_the_most_accurate_within_its_time_and_proxy_if_it_gains_enough():
    default = row("default", bad2=10.0, oakd=5.5, times_sgbm=4.0)
    rows = [default,
            row("too slow", bad2=5.0, times_sgbm=12.01),
            row("proxy worse", bad2=6.0, oakd=5.501),
            row("at 3x", bad2=9.0, times_sgbm=12.0),
            row("quicker, less gain", bad2=9.5, times_sgbm=4.5)]
    assert best_choice(rows)["setting"] == "at 3x"
    assert best_choice([default, row("gains 0.2", bad2=9.8)])["setting"] == "gains 0.2"
    assert best_choice([default, row("gains 0.19", bad2=9.81)]) is default


def test_the_grid_starts_at_the_default_and_holds_each_setting_once():
    settings = grid()
    assert settings[0] == QUALITIES[DEFAULT_QUALITY] and len(set(settings)) == len(settings)


def test_the_retime_takes_the_recorded_settings_that_clear_fast_s_bars():
    with open(RECORDS / "quality-scoring-2026-12-22.json") as recorded:
        scoring = json.load(recorded)
    candidates = retime_candidates(scoring)
    assert candidates[0] is scoring["rows"][0]  # the default, timed beside them
    lowered = {(c["quality"]["network_resolution"], c["quality"]["iterations"],
                c["quality"]["edge_passes"], c["quality"]["surface_cell_px"])
               for c in candidates[1:] if c["quality"]["network_resolution"] < 1}
    # of the settings with the network downscaled, the four docs/experiments.md names
    assert lowered == {(0.625, 2, 1, None), (0.625, 2, 1, 16), (0.75, 2, 1, None),
                       (0.75, 2, 1, 16)}
    bar = scoring["sgbm_at_its_best"]
    assert all(c["moto_bad2"] < bar["bad2"] and c["oakd"] < scoring["reference"]["oakd"]
               for c in candidates[1:])
