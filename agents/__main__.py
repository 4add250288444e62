"""python -m agents: one robot process (mapping, navigation, choice, relaying)."""
from __future__ import annotations

import argparse
import sys

from agents.robot import Robot
from protocol.cli import add_common, positive_float, positive_int, setup_logging
from protocol.messages import RobotConfig
from protocol.node import serve


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m agents", description=__doc__)
    p.add_argument("--id", type=positive_int, required=True, help="robot id, 1..N (node 0 is central)")
    p.add_argument("--config-timeout", type=positive_float, default=120.0,
                   help="wall seconds to wait for this robot's configuration from the world (default 120)")
    add_common(p)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    setup_logging(args.log_level, f"robot{args.id}")
    return serve("python -m agents", args.connect, args.id, RobotConfig, Robot, robot=True,
                 config_timeout_s=args.config_timeout)


if __name__ == "__main__":
    sys.exit(main())
