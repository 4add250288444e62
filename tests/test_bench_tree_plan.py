"""bench/bench_tree_plan.py runs and prints its figures (a small explored radius keeps it short)."""
from bench.bench_tree_plan import main


def test_the_tree_plan_bench_prints_the_baseline_and_a_campus_plan(capsys):
    assert main(["--robots", "10", "--radii", "8"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("baseline: office, 4 robots at 4 m")
    assert out[1].startswith("campus, 10 robots at 4 m, 8 m explored:") and "x the baseline" in out[1]
