"""python -m central: the central station at the radio source (merging, frontiers, iterations)."""
from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

from central.station import Station
from protocol import keys
from protocol.cli import add_common, setup_logging
from protocol.codec import FrameError, decode
from protocol.messages import MissionConfig
from protocol.node import LockstepNode
from protocol.session import fetch, open_client


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m central", description=__doc__)
    p.add_argument("--out", type=Path, default=None, help="save the merged map here (map.yaml + map.pgm)")
    p.add_argument("--config-timeout", type=float, default=120.0,
                   help="wall seconds to wait for the mission configuration from the world (default 120)")
    add_common(p)
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    setup_logging(args.log_level, "central")
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        session = open_client(args.connect)
    except ConnectionError as e:
        print(f"python -m central: error: {e}", file=sys.stderr)
        return 1
    try:
        try:
            mission = decode(fetch(session, keys.config(0), args.config_timeout), MissionConfig)
        except (TimeoutError, FrameError) as e:
            print(f"python -m central: error: no valid mission configuration: {e}", file=sys.stderr)
            return 1
        node = LockstepNode(session, 0, Station(mission, args.out), robot=False)
        reason = node.run()
        logging.getLogger("central").info("central exits: %s", reason)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        session.close()


if __name__ == "__main__":
    sys.exit(main())
