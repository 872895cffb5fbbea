"""bench/training.py's timing from a training log."""
from bench.training import WARM_UP, steps_per_second


def test_steps_per_second_counts_after_the_warm_up(tmp_path):
    log = tmp_path / "run.csv"
    def wall(step):  # 2 s a step during the warm-up, 0.5 s after it
        return 2.0 * step if step < WARM_UP else 2.0 * WARM_UP + 0.5 * (step - WARM_UP)
    rows = ["step,wall_seconds"] + [f"{s},{wall(s)}" for s in range(1, 31)]
    log.write_text("\n".join(rows) + "\n")
    # after step 10 each step takes 0.5 s: 2 steps per second; the slow warm-up is left out
    assert abs(steps_per_second(log) - 2.0) < 1e-9
