"""python -m world: the simulator, the radio medium and (by default) the Zenoh router."""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

import zenoh

from protocol import access, keys
from protocol.cli import (add_common, endpoint, endpoints_in_use, non_negative_int, own_credentials, own_tls,
                          own_zenoh_config, point, positive_float, positive_int, router_spec, routers_of,
                          setup_logging)
from protocol.codec import encode
from protocol.session import DEFAULT_ENDPOINT, WORLD_ZID, RouterSecurity, open_client, open_router
from recording.live_sink import DEFAULT_PORT as LIVE_PORT
from recording.live_sink import live_port
from world.configs import mission_config, robot_config, with_overrides
from world.faults import FaultError, FaultSchedule
from world.faults import parse as parse_fault
from world.recorder import Recorder
from world.scenario import ScenarioError, load_scenario
from world.server import WorldServer
from world.sim import World
from world.startup import Reporter, StartupStatus


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m world", description=__doc__)
    p.add_argument("--scenario", default="house",
                   help="built-in scenario name (house, office, campus), a scenario YAML, or a map_server YAML (needs --source)")
    p.add_argument("--robots", type=positive_int, default=None, help="number of robots (default: the scenario's)")
    p.add_argument("--range", dest="range_m", type=positive_float, default=None,
                   help="radio range r in metres (default: the scenario's)")
    p.add_argument("--seed", type=non_negative_int, default=1, help="random seed for noise and radio (default 1)")
    p.add_argument("--source", type=point, default=None, help="x,y of the radio source, for a bare map YAML")
    p.add_argument("--merge", choices=["known", "features"], default=None,
                   help="how central merges maps: known start poses, or features from the maps alone "
                        "(default: the scenario's, else known)")
    p.add_argument("--teammate-fixes", choices=["on", "off"], default=None,
                   help="robots' SLAM takes position fixes from teammates seen in the scan, or each robot uses "
                        "its own odometry and lidar only (default: the scenario's slam.teammate_fixes, else on)")
    p.add_argument("--listen", type=endpoint, default=None,
                   help=f"endpoint the world's Zenoh router listens on (default: the --zenoh-config file's "
                        f"listen/endpoints, else {DEFAULT_ENDPOINT})")
    p.add_argument("--connect", type=endpoint, default=None,
                   help="connect to an existing Zenoh router instead of hosting one")
    p.add_argument("--out", type=Path, default=None, help="write result.json and final.png here")
    p.add_argument("--rtf", type=positive_float, default=None,
                   help="tick at this real-time factor instead of lockstep (demos; not reproducible)")
    p.add_argument("--liveness", type=positive_float, default=20.0,
                   help="wall seconds a node may stay silent before the world drops it (default 20)")
    p.add_argument("--startup-timeout", type=positive_float, default=180.0,
                   help="wall seconds to wait for every node to come up (default 180)")
    p.add_argument("--max-sim-time", type=positive_float, default=None, help="override the scenario's sim-time cap (s)")
    p.add_argument("--max-iterations", type=positive_int, default=None, help="override the scenario's iteration cap")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="set any scenario field, e.g. radio.latency_s=0.1 (value read as YAML, validated as in the "
                        "file; repeatable)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="a fault to inject, e.g. kill:robot2@120s, stop:robot2@200s+40s, kill:central@iteration2 "
                        "(repeatable; added to the scenario's faults; needs --supervised)")
    p.add_argument("--supervised", action="store_true",
                   help="a supervisor (relaymap run) reads this process's fault requests on stdout and answers "
                        "on stdin once it has sent the signal")
    p.add_argument("--users", type=Path, default=None, metavar="FILE",
                   help="the router's user:password dictionary, one line per process (relaymap credentials makes "
                        "it); the router admits these users only, each with its role's rights")
    p.add_argument("--router", dest="routers", type=router_spec, action="append", default=[],
                   metavar="NAME=ROBOTS",
                   help="another host's router (python -m protocol.router --name NAME) that joins this one as user "
                        "router-NAME and carries robots ROBOTS (e.g. hostb=2,3): it may do what those robots may, "
                        "nothing else (repeatable; docs/deployment.md, \"Across hosts\")")
    p.add_argument("--no-auth", action="store_true",
                   help="an open router: any process that reaches the port may join, read the ground truth and "
                        "forge messages (protocol experiments only)")
    p.add_argument("--record", action="store_true",
                   help="record the run as ROS 2 topics in OUT/run.mcap (needs --out; docs/recording.md)")
    p.add_argument("--live", type=live_port, nargs="?", const=LIVE_PORT, default=None, metavar="PORT",
                   help=f"serve the same topics to Foxglove over WebSocket on 127.0.0.1:PORT (default {LIVE_PORT})")
    add_common(p, connect=False)
    return p


def run_feed(args, scenario, world):
    """The recording's and live view's feed (world/run_feed.py) for --record and --live, or None; a file
    that cannot be made or a port that is taken stops with SystemExit(2) and says which flag."""
    if not args.record and args.live is None:
        return None
    from recording.topics import Topics
    from world.run_feed import RunFeed, metadata

    sinks = []
    try:
        if args.record:
            from recording.mcap_sink import McapSink

            flag = "--record"
            args.out.mkdir(parents=True, exist_ok=True)
            sinks.append(McapSink(args.out / "run.mcap", metadata(scenario, args.seed)))
            print(f"world: recording to {args.out / 'run.mcap'}", flush=True)
        if args.live is not None:
            from recording.live_sink import LiveSink

            flag = "--live"
            sinks.append(LiveSink(args.live))
            print(f"world: live view on ws://127.0.0.1:{sinks[-1].port} (in Foxglove: open connection, "
                  f"Foxglove WebSocket)", flush=True)
    except (OSError, RuntimeError) as e:  # the file cannot be made, or the live port is taken
        for sink in sinks:
            sink.close()
        print(f"python -m world: error: argument {flag}: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    return RunFeed(world, Topics(sinks))


def parse_args(argv=None):
    return parser().parse_args(argv)


def router_security(p: argparse.ArgumentParser, args, robots, certificates: bool,
                    routers: dict | None = None) -> RouterSecurity | None:
    """What the world's router enforces: the users of --users, the world's own --credentials, and each
    node's rights (protocol/access.py). Stops with a message when authentication is neither set up nor
    explicitly turned off."""
    if args.no_auth:
        if args.users is not None:
            p.error("argument --no-auth: not with --users")
        return None
    if args.users is None:
        p.error("the router requires authentication: give --users FILE and --credentials FILE "
                "(relaymap credentials makes them), or --no-auth for an open router")
    if not args.users.is_file():
        p.error(f"argument --users: no such file: {args.users}")
    own = own_credentials(p, args.credentials, access.WORLD_USER)
    if own is None:
        p.error("argument --credentials: the router needs the world's own credentials with --users")
    return RouterSecurity(args.users, own, access.access_control(robots, certificates, routers))


def main(argv=None) -> int:
    p = parser()
    args = p.parse_args(argv)
    setup_logging(args.log_level, "world")
    try:
        scenario = load_scenario(args.scenario, robots=args.robots, range_m=args.range_m, seed=args.seed,
                                 source=args.source, overrides=args.overrides)
    except ScenarioError as e:
        print(f"python -m world: error: {e}", file=sys.stderr)
        return 2
    scenario = with_overrides(scenario, args)
    robots = range(1, scenario.n_robots + 1)  # World numbers its robots so
    try:
        schedule = FaultSchedule([*scenario.faults, *(parse_fault(f, scenario.n_robots) for f in args.fault)])
    except FaultError as e:
        p.error(f"argument --fault: {e}")
    if schedule.pending and not args.supervised:
        p.error("faults need a supervisor to send the signals: run them with relaymap run --fault (or give "
                "--supervised and answer the world's requests)")
    routers = routers_of(p, args.routers, scenario.n_robots)
    if routers and args.connect:
        p.error("argument --router: only with the world hosting the router (not with --connect)")
    if args.record and args.out is None:
        p.error("argument --record: needs --out (the recording goes to OUT/run.mcap)")
    mode, direction = ("client", "connect") if args.connect else ("router", "listen")
    zenoh_file = own_zenoh_config(p, args.zenoh_config, mode)
    where = endpoints_in_use(args.connect or args.listen, zenoh_file, direction, mode)
    tls = own_tls(p, args.tls, access.WORLD_USER, where)
    if args.connect:
        own = own_credentials(p, args.credentials, access.WORLD_USER)
    else:
        security = router_security(p, args, robots, certificates=tls is not None, routers=routers)
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    world = World(scenario, seed=args.seed)
    if args.connect:
        session = open_client(args.connect, credentials=own, tls=tls, zenoh_file=zenoh_file)
    else:
        if security is None:
            print("world: WARNING: the router is open (--no-auth): any local process can join and forge messages",
                  file=sys.stderr, flush=True)
        session = open_router(args.listen, security, tls, zenoh_file, zid=WORLD_ZID)
    feed = None
    # from here to the first tick the nodes hear that the world is there (world/startup.py)
    status_pub = session.declare_publisher(keys.CONTROL_STARTING, allowed_destination=zenoh.Locality.REMOTE)
    status = StartupStatus(status_pub.put).start()
    try:
        mission = encode(mission_config(scenario, world))
        robot_cfg = {i: encode(robot_config(scenario, world, i)) for i in world.robots}

        def serve(query):
            node = keys.node_from_key(str(query.key_expr))
            if node == 0:
                query.reply(query.key_expr, mission)
            elif node in robot_cfg:
                query.reply(query.key_expr, robot_cfg[node])

        queryable = session.declare_queryable(keys.CONFIG_ALL, serve)
        print(f"world: scenario {scenario.name}, {len(world.robots)} robots, range {scenario.radio.range_m} m, "
              f"seed {args.seed}; router on {', '.join(where)}", flush=True)
        recorder = Recorder(scenario, world, args.seed, progress=Reporter("the evaluation mask", status))
        feed = run_feed(args, scenario, world)
        server = WorldServer(session, world, recorder, out_dir=args.out, liveness_s=args.liveness,
                             startup_s=args.startup_timeout, rtf=args.rtf, faults=schedule,
                             supervisor=sys.stdin if args.supervised else None, feed=feed, status=status)
        result = server.run()
        queryable.undeclare()
        if result is None:
            return 1
        print(f"world: done after {result['iterations']} iterations, completion {result['completion_pct']:.1f} %, "
              f"sim {result['sim_time_s']:.0f} s, wall {result['wall_time_s']:.0f} s", flush=True)
        if args.out:
            print(f"world: results in {args.out}", flush=True)
        return 0
    except KeyboardInterrupt:
        print("world: interrupted", file=sys.stderr)
        return 130
    finally:
        status.stop()
        if feed is not None:
            feed.close()
        session.close()


if __name__ == "__main__":
    sys.exit(main())
