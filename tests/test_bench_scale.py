"""bench/bench_scale.py: what it reads of a run that ends without result.json, and how it prints it."""
from bench.bench_scale import PLAIN_PROGRESS, table
from relaymap.progress import Progress


def test_the_bench_reads_relaymap_runs_plain_progress_line():
    line = Progress(t=3450.0, iteration=26, coverage=92.2, wall=5536.4, rtf=0.62, live=(0, 1, 2), cap_t=7200).plain()
    m = PLAIN_PROGRESS.match(line)
    assert m is not None, line
    assert (int(m.group(1)), float(m.group(2)), float(m.group(3))) == (26, 92.2, 3450.0)


def _row(robots, ended=None, radio=True):
    row = {"robots": robots, "sim_s": 100.0, "wall_s": 50.0, "iterations": 3, "completion_pct": 40.0,
           "cpu_per_sim_s": 0.5 * robots, "cpu_per_sim_s_by_kind": {"world": 0.1, "central": 0.1, "agents": 0.3},
           "agent_cpu_per_robot_per_sim_s": 0.1, "peak_rss_mib": {"world": 100, "central": 120, "agents": 110},
           "processes": {"world": 1, "central": 1, "agents": robots}, "real_time_factor": 2.0,
           "deliveries_per_sim_s": 10.0 * robots if radio else None,
           "beacon_bytes_per_node_per_sim_s": 500.0 if radio else None, "beacon_share": 0.8 if radio else None}
    if ended:
        row["ended"] = ended
    return row


def test_an_interrupted_run_is_printed_with_its_figures_and_without_radio_ones():
    lines = table([_row(4), _row(30, ended="interrupted", radio=False)]).splitlines()
    assert "[1.00x]" in lines[2]
    last = lines[3]
    assert last.lstrip().startswith("30 | 15.00") and "[7.50x]" in last      # CPU against the 4-robot row
    assert "| - [-] | - [-] | - %" in last and last.endswith("(interrupted)")
