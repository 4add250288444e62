"""The relaymap command."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from protocol.cli import non_negative_int, positive_float, positive_int


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="relaymap", description="Communication-constrained multi-robot exploration")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one exploration: world, central and N robots as processes")
    run.add_argument("--scenario", default="house",
                     help="built-in scenario (house, office), a scenario YAML, or a map_server YAML with --source")
    run.add_argument("--robots", type=positive_int, default=None, help="number of robots (default: the scenario's)")
    run.add_argument("--range", dest="range_m", type=positive_float, default=None, help="radio range in metres")
    run.add_argument("--seed", type=non_negative_int, default=1, help="random seed (default 1)")
    run.add_argument("--source", default=None, help="x,y of the radio source, for a bare map_server YAML")
    run.add_argument("--out", type=Path, default=None, help="results folder (default runs/<scenario>-<time>)")
    run.add_argument("--rtf", type=positive_float, default=None,
                     help="tick at this real-time factor instead of lockstep (demos; not reproducible)")
    run.add_argument("--port", type=positive_int, default=None, help="Zenoh router port (default: a free one)")
    run.add_argument("--merge", choices=["known", "features"], default=None,
                     help="map merging: known start poses, or features from the maps alone (default: scenario's)")
    run.add_argument("--teammate-fixes", choices=["on", "off"], default=None,
                     help="SLAM fixes from teammates seen in the scan, or each robot on its own odometry and"
                          " lidar only (default: the scenario's, else on)")
    run.add_argument("--max-sim-time", type=positive_float, default=None, help="cap on sim time (s)")
    run.add_argument("--max-iterations", type=positive_int, default=None, help="cap on iterations")
    run.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    args = p.parse_args(argv)

    from world.scenario import ScenarioError, load_scenario

    source = None
    if args.source is not None:
        from protocol.cli import point
        try:
            source = point(args.source)
        except argparse.ArgumentTypeError as e:
            p.error(f"argument --source: {e}")
    try:
        scenario = load_scenario(args.scenario, robots=args.robots, range_m=args.range_m, seed=args.seed,
                                 source=source)
    except ScenarioError as e:
        print(f"relaymap: error: {e}", file=sys.stderr)
        return 2
    out = args.out or Path("runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    world_args = ["--scenario", args.scenario, "--seed", str(args.seed), "--robots", str(len(scenario.start_poses))]
    if args.range_m is not None:
        world_args += ["--range", str(args.range_m)]
    if args.source is not None:
        world_args += ["--source", args.source]
    if args.rtf is not None:
        world_args += ["--rtf", str(args.rtf)]
    if args.merge is not None:
        world_args += ["--merge", args.merge]
    if args.teammate_fixes is not None:
        world_args += ["--teammate-fixes", args.teammate_fixes]
    if args.max_sim_time is not None:
        world_args += ["--max-sim-time", str(args.max_sim_time)]
    if args.max_iterations is not None:
        world_args += ["--max-iterations", str(args.max_iterations)]
    from relaymap.launcher import Launcher

    print(f"relaymap: {scenario.name}, {len(scenario.start_poses)} robots, range {scenario.radio.range_m} m, "
          f"seed {args.seed}; results go to {out}", flush=True)
    return Launcher(world_args, len(scenario.start_poses), out, port=args.port, log_level=args.log_level,
                    print_fn=lambda *a, **k: print(*a, flush=True)).run()


if __name__ == "__main__":
    sys.exit(main())
