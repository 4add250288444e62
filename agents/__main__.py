"""python -m agents: one robot process (mapping, navigation, choice, relaying)."""
from __future__ import annotations

import argparse
import sys

from agents.robot import Robot
from protocol.access import user_for
from protocol.cli import (add_common, add_state, check_state, endpoints_in_use, own_credentials, own_tls,
                          own_zenoh_config, positive_float, positive_int, setup_logging)
from protocol.messages import RobotConfig
from protocol.node import serve


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m agents", description=__doc__)
    p.add_argument("--id", type=positive_int, required=True, help="robot id, 1..N (node 0 is central)")
    p.add_argument("--config-timeout", type=positive_float, default=120.0,
                   help="wall seconds the world may stay silent (its start-up status counts as a sign of life) "
                        "before this node gives up with exit code 75, waiting for its configuration or a tick "
                        "(default 120)")
    add_common(p)
    add_state(p)
    return p


def main(argv=None) -> int:
    p = parser()
    args = p.parse_args(argv)
    check_state(p, args)
    credentials = own_credentials(p, args.credentials, user_for(args.id))
    zenoh_file = own_zenoh_config(p, args.zenoh_config, "client")
    tls = own_tls(p, args.tls, user_for(args.id), endpoints_in_use(args.connect, zenoh_file, "connect", "client"))
    setup_logging(args.log_level, f"robot{args.id}")
    return serve("python -m agents", args.connect, args.id, RobotConfig, Robot, robot=True,
                 config_timeout_s=args.config_timeout, credentials=credentials, tls=tls,
                 state_path=args.state, resume=args.resume, handler_type=Robot, zenoh_file=zenoh_file)


if __name__ == "__main__":
    sys.exit(main())
