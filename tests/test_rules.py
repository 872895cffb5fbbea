"""The choices of docs/methods.md, reproduced from their recorded tables (docs/experiments.md):
SGBM's own setting (bench.sgbm_choice), the edge step (bench.edges) and sgbm-fused's
refinements (bench.iterations)."""
from bench import iterations
from bench.edges import winner
from bench.sgbm_choice import chosen, passes_gate, within_budget
from stereo_cli.methods.classical import SgbmSetting


def test_sgbm_s_setting_is_the_recorded_winner_of_its_recorded_rows():
    def row(mode, block, uniqueness, speckle, bad2, error, consistent):
        return {"setting": SgbmSetting(block, mode, 8, 32, uniqueness, speckle),
                "bad2": bad2, "error": error, "consistent": consistent}
    rows = [row("3-way", 5, 10, 100, 20.97, 5.492, 70.4),  # the current setting
            row("HH", 3, 10, 0, 20.05, 5.104, 70.2),
            row("HH", 3, 5, 0, 20.06, 5.033, 70.7),
            row("HH", 3, 5, 100, 19.78, 5.259, 71.0),
            row("HH", 3, 15, 0, 20.28, 5.165, 69.7),
            row("HH", 5, 5, 0, 20.62, 5.234, 72.9),
            row("SGBM", 3, 10, 0, 20.73, 5.196, 68.8),
            row("3-way", 3, 5, 100, 20.76, 5.267, 68.5),
            row("3-way", 3, 5, 0, 19.00, 4.900, 60.0)]  # keeps too few pixels: out
    # rank sums 2 + 2 and 3 + 1 tie: the lower synthetic bad-2 wins
    assert chosen(rows, rows[0]["setting"])["setting"] == SgbmSetting(3, "HH", 8, 32, 10, 0)


def test_only_settings_within_the_time_budget_are_scored():
    current, quick, slow = (SgbmSetting(5, "3-way", 8, 32, 10, 100),
                            SgbmSetting(3, "3-way", 8, 32, 5, 0), SgbmSetting(3, "HH", 8, 32, 10, 0))
    seconds = {current: 0.080, quick: 0.134, slow: 0.136}
    # the ceiling: 80 ms + 10 % of a 550 ms default = 135 ms
    assert within_budget(seconds, 0.550, current) == [current, quick]


def test_a_new_sgbm_setting_ships_only_through_the_default_s_gate():
    def row(epe, bad2, error, seconds):
        return {"motorcycle": {"epe": epe, "bad2": bad2}, "oakd": {"error": error},
                "seconds": seconds}
    current = row(1.259, 8.31, 5.510, 0.550)
    assert passes_gate(current, row(1.250, 8.20, 5.510, 0.605))  # 10 % slower at most
    assert not passes_gate(current, row(1.250, 8.20, 5.510, 0.606))
    assert not passes_gate(current, row(1.259, 8.20, 5.400, 0.550))  # EPE not lower
    assert not passes_gate(current, row(1.250, 8.31, 5.400, 0.550))  # bad-2 not lower
    assert not passes_gate(current, row(1.250, 8.20, 5.511, 0.550))  # OAK-D error higher


def edge_rows(a_step_s: float) -> list[dict]:
    """bench.edges' recorded rows (docs/experiments.md), A's step taking a_step_s."""
    def row(name, passes, epe, bad2, error, step_s):
        return {"name": name, "passes": passes, "motorcycle": {"epe": epe, "bad2": bad2},
                "oakd": {"error": error}, "default_s": 0.558, "step_s": step_s}
    return [row("none", 0, 1.305, 8.84, 5.517, 0.0), row("A", 1, 1.259, 8.31, 5.510, a_step_s),
            row("B", 2, 1.273, 8.36, 5.523, 0.0655)]


def test_the_edge_step_is_the_recorded_winner_within_its_time_budget():
    assert winner(edge_rows(0.0331))["name"] == "A"
    # B raises the OAK-D error; A at its first form's 18 % is over the 10 % budget
    assert winner(edge_rows(0.18 * 0.558))["name"] == "none"


def refinement_rows(i1_seconds: float) -> list[dict]:
    """bench.iterations' recorded rows (docs/experiments.md), i1 taking i1_seconds."""
    def row(count, epe, bad2, error, seconds):
        return {"iterations": count, "motorcycle": {"epe": epe, "bad2": bad2},
                "oakd": {"error": error}, "seconds": seconds}
    return [row(1, 1.251, 8.50, 5.502, i1_seconds), row(2, 1.259, 8.31, 5.510, 0.358),
            row(3, 1.265, 8.26, 5.516, 0.416)]


def test_sgbm_fused_keeps_two_refinements_as_its_recorded_table_says():
    # i3 has the lowest bad-2 but the highest OAK-D error: out; i2 and i1 are within 0.2
    # points, and i1 was not the faster at 375x1242
    assert iterations.winner(refinement_rows(0.365), current=2)["iterations"] == 2
    # had i1 been faster, it would have won
    assert iterations.winner(refinement_rows(0.300), current=2)["iterations"] == 1
