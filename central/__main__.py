"""python -m central: the central station at the radio source (merging, frontiers, iterations)."""
from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from central.station import Station
from protocol.access import CENTRAL, user_for
from protocol.cli import (add_common, add_state, check_state, endpoints_in_use, own_credentials, own_tls,
                          own_zenoh_config, positive_float, setup_logging)
from protocol.messages import MissionConfig
from protocol.node import serve


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m central", description=__doc__)
    p.add_argument("--out", type=Path, default=None, help="save the merged map here (map.yaml + map.pgm)")
    p.add_argument("--config-timeout", type=positive_float, default=120.0,
                   help="wall seconds the world may stay silent (its start-up status counts as a sign of life) "
                        "before this node gives up with exit code 75, waiting for its configuration or a tick "
                        "(default 120)")
    p.add_argument("--merge", choices=["known", "features"], default=None,
                   help="merge with the known start poses or from map features alone (default: the mission's)")
    add_common(p)
    add_state(p)
    return p


def main(argv=None) -> int:
    p = parser()
    args = p.parse_args(argv)
    check_state(p, args)
    credentials = own_credentials(p, args.credentials, user_for(CENTRAL))
    zenoh_file = own_zenoh_config(p, args.zenoh_config, "client")
    tls = own_tls(p, args.tls, user_for(CENTRAL), endpoints_in_use(args.connect, zenoh_file, "connect", "client"))
    setup_logging(args.log_level, "central")
    def station(mission: MissionConfig) -> Station:
        if args.merge is not None:
            mission = dataclasses.replace(mission, merge=args.merge)
        return Station(mission, args.out)

    return serve("python -m central", args.connect, CENTRAL, MissionConfig, station, robot=False,
                 config_timeout_s=args.config_timeout, credentials=credentials, tls=tls,
                 state_path=args.state, resume=args.resume, handler_type=Station, zenoh_file=zenoh_file)


if __name__ == "__main__":
    sys.exit(main())
