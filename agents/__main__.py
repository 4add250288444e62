"""python -m agents: one robot process (mapping, navigation, choice, relaying)."""
from __future__ import annotations

import argparse
import logging
import signal
import sys

from agents.robot import Robot
from protocol import keys
from protocol.cli import add_common, positive_int, setup_logging
from protocol.codec import FrameError, decode
from protocol.messages import RobotConfig
from protocol.node import LockstepNode
from protocol.session import fetch, open_client


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m agents", description=__doc__)
    p.add_argument("--id", type=positive_int, required=True, help="robot id, 1..N (node 0 is central)")
    p.add_argument("--config-timeout", type=float, default=120.0,
                   help="wall seconds to wait for this robot's configuration from the world (default 120)")
    add_common(p)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    setup_logging(args.log_level, f"robot{args.id}")
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        session = open_client(args.connect)
    except ConnectionError as e:
        print(f"python -m agents: error: {e}", file=sys.stderr)
        return 1
    try:
        try:
            cfg = decode(fetch(session, keys.config(args.id), args.config_timeout), RobotConfig)
        except (TimeoutError, FrameError) as e:
            print(f"python -m agents: error: no valid configuration for robot {args.id}: {e}", file=sys.stderr)
            return 1
        node = LockstepNode(session, args.id, Robot(cfg), robot=True)
        reason = node.run()
        logging.getLogger("agents").info("robot %d exits: %s", args.id, reason)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
