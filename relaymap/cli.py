"""The relaymap command."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from protocol.cli import (add_zenoh_config, endpoint, non_negative_int, positive_float, positive_int, router_name,
                          router_spec, routers_of)


def _scenario_flags(p: argparse.ArgumentParser) -> None:
    """What ``run`` and ``sweep`` share: the scenario and what may override it."""
    p.add_argument("--scenario", default="house",
                   help="built-in scenario (house, office, campus), a scenario YAML, or a map_server YAML with --source")
    p.add_argument("--source", default=None, help="x,y of the radio source, for a bare map_server YAML")
    p.add_argument("--merge", choices=["known", "features"], default=None,
                   help="map merging: known start poses, or features from the maps alone (default: scenario's)")
    p.add_argument("--teammate-fixes", choices=["on", "off"], default=None,
                   help="SLAM fixes from teammates seen in the scan, or each robot on its own odometry and"
                        " lidar only (default: the scenario's, else on)")
    p.add_argument("--policy", choices=["tree", "thesis", "greedy"], default=None,
                   help="who goes where: tree (relay tree over viewpoints, the default), thesis (Algorithms 6"
                        " and 7), greedy (nearest frontier, radio ignored); short for --set hierarchy.policy=")
    p.add_argument("--max-sim-time", type=positive_float, default=None, help="cap on sim time (s)")
    p.add_argument("--max-iterations", type=positive_int, default=None, help="cap on iterations")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="set any scenario field, e.g. radio.latency_s=0.1 or radio.burst.bad_fraction=0.2 (value "
                        "read as YAML, validated as in the file; repeatable; docs/scenarios.md)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="inject a fault: kill:robot2@120s (lost for good), restart:robot2@120s+10s, "
                        "stop:robot2@200s+40s, kill:central@iteration2[+10s] (restarted); repeatable, added "
                        "to the scenario's faults (docs/architecture.md, \"Faults\")")


def _override_args(args) -> list[str]:
    """The world's flags for what the command line overrides in the scenario."""
    out = []
    if args.source is not None:
        out += ["--source", args.source]
    if args.merge is not None:
        out += ["--merge", args.merge]
    if args.teammate_fixes is not None:
        out += ["--teammate-fixes", args.teammate_fixes]
    if args.max_sim_time is not None:
        out += ["--max-sim-time", str(args.max_sim_time)]
    if args.max_iterations is not None:
        out += ["--max-iterations", str(args.max_iterations)]
    for f in getattr(args, "fault", []):
        out += ["--fault", f]
    if getattr(args, "policy", None) is not None:
        out += ["--set", f"hierarchy.policy={args.policy}"]
    for o in args.overrides:
        out += ["--set", o]
    return out


def _check_faults(p: argparse.ArgumentParser, args, robots: int) -> None:
    """Each --fault must parse for a team of ``robots`` (world/faults.py), before anything starts."""
    from world.faults import FaultError, parse

    for f in getattr(args, "fault", []):
        try:
            parse(f, robots)
        except FaultError as e:
            p.error(f"argument --fault: {e}")


# what relaymap run sets for each process itself, so a file it hands to every process may not
RUN_SETS = {"listen/endpoints": "every endpoint (tcp/127.0.0.1 at --port)",
            "connect/endpoints": "every endpoint (tcp/127.0.0.1 at --port)",
            "id": "each process's Zenoh id (one file goes to every process, and ids must differ)"}


def _zenoh_config_args(p: argparse.ArgumentParser, args) -> list[str]:
    """--zenoh-config for every process of a run, checked here once for the router and for a client,
    so that a bad file stops before anything starts (exit 2)."""
    if args.zenoh_config is None:
        return []
    from protocol.cli import own_zenoh_config

    settings = own_zenoh_config(p, args.zenoh_config, "router")
    own_zenoh_config(p, args.zenoh_config, "client")
    for path, what in RUN_SETS.items():
        node = settings
        for part in path.split("/"):
            node = node.get(part) if isinstance(node, dict) else None
        if node is not None:
            p.error(f"argument --zenoh-config: {args.zenoh_config}: sets {path}, but relaymap {args.command} sets "
                    f"{what}")
    return ["--zenoh-config", str(args.zenoh_config)]


def _in_process(scenario, args) -> int:
    """``relaymap inprocess``: the run in this process; prints how it ended and the evaluation."""
    import json

    from relaymap.inprocess import run_in_process
    from world.configs import with_overrides

    res = run_in_process(with_overrides(scenario, args), args.seed, out_dir=args.out)
    print(f"relaymap inprocess: {res['scenario']}, {res['robots']} robots, range {res['range_m']} m, seed {res['seed']}:"
          f" {res['iterations']} iterations, completion {res['completion_pct']:.1f} %; ended: {res['end_reason']};"
          f" sim {res['sim_time_s']:.1f} s in {res['wall_time_s']:.0f} s wall")
    for key in ("radio", "ate", "ate_odometry", "map_quality", "merge"):
        print(key, json.dumps(res[key]))
    if args.out is not None:
        print(f"  results: {args.out / 'result.json'}")
    return 0


def _credentials(robots: int, out: Path, routers: dict | None = None) -> int:
    """``relaymap credentials``: fresh credentials for the world, central, ``robots`` robots and the host
    routers of ``routers`` ({name: robots}), and each host router's dictionary of its robots."""
    from protocol import access

    paths = access.write_run_credentials(out, access.new_credentials(range(1, robots + 1), routers or {}), routers)
    hosts = {k: paths.pop(k) for k in list(paths) if k.startswith("dictionary-")}
    print(f"relaymap credentials: the router's dictionary {paths.pop('dictionary')}, and for each process its own "
          f"file: {', '.join(str(p) for p in paths.values())}")
    for key, path in hosts.items():
        name = key[len("dictionary-"):]
        print(f"  host router {name}: python -m protocol.router --name {name} --robots "
              f"{','.join(map(str, routers[name]))} --users {path} --credentials {out / f'router-{name}.cred'} ...")
    print(f"  python -m world --users {out / 'users.txt'} --credentials {out / 'world.cred'} ...; "
          f"python -m central --credentials {out / 'central.cred'} ...; "
          f"python -m agents --id K --credentials {out}/robotK.cred ...; "
          f"relaymap ctl --credentials {out / 'operator.cred'} --port PORT status")
    return 0


def _ctl(p: argparse.ArgumentParser, args) -> int:
    """``relaymap ctl``: one command to a running world's console, as the run's operator."""
    from protocol.access import OPERATOR_USER
    from protocol.cli import endpoints_in_use, own_credentials, own_tls, own_zenoh_config
    from protocol.session import open_client
    from relaymap.ctl import NoAnswer, ask, describe

    settings = own_zenoh_config(p, args.zenoh_config, "client")
    flag = args.connect or (f"tcp/127.0.0.1:{args.port}" if args.port else None)
    in_use = endpoints_in_use(flag, settings, "connect", "client")
    connect = ", ".join(in_use)
    creds = own_credentials(p, args.credentials, OPERATOR_USER)
    tls = own_tls(p, args.tls, OPERATOR_USER, in_use)
    try:
        session = open_client(flag, timeout_s=args.timeout, credentials=creds, tls=tls, zenoh_file=settings)
    except ConnectionError as e:
        print(f"relaymap ctl: error: {e}", file=sys.stderr)
        return 1
    try:
        status = ask(session, args.action, timeout_s=args.timeout)
    except NoAnswer as e:
        print(f"relaymap ctl: error: {e} at {connect}", file=sys.stderr)
        return 1
    finally:
        session.close()
    print(describe(status))
    return 0 if status.ok else 1


def _bound(p: argparse.ArgumentParser, args, source) -> int:
    """``relaymap bound``: the reach bound (world/reach_bound.py) per team size and range, as a table."""
    import json

    from world.reach_bound import reach_bound
    from world.scenario import ScenarioError, load_scenario

    rows = []
    for n in args.robots:
        for r in args.range_m:
            try:
                sc = load_scenario(args.scenario, robots=n, range_m=r, source=source, overrides=args.overrides)
            except ScenarioError as e:
                print(f"relaymap: error: {e}", file=sys.stderr)
                return 2
            rows.append(reach_bound(sc, robots=n).to_dict())
            b = rows[-1]
            radio = "disk through walls" if sc.radio.model == "disk" and not sc.radio.occlusion else (
                "line-of-sight disk" if sc.radio.model == "disk" else "path loss through walls")
            print(f"relaymap bound: {sc.name}, {n} robot{'' if n == 1 else 's'}, range {b['range_m']:g} m ({radio}): {b['bound_pct']:.2f} % "
                  f"of m_complete ({b['connected_pct']:.2f} % without leaving the chain's reach); {b['positions']} of "
                  f"{b['samples']} sample positions within {n} hops", flush=True)
    if args.json:
        print(json.dumps(rows))
    return 0


def _render(p: argparse.ArgumentParser, run_dir: Path, out: Path | None) -> int:
    """``relaymap render``: the video of a recorded run."""
    mcap = run_dir / "run.mcap"
    if not mcap.is_file():
        p.error(f"argument OUT: no recording {mcap} (record a run with relaymap run --record)")
    from recording.render import RenderError, render

    out = out or run_dir / "run.mp4"
    try:
        frames = render(mcap, out)
    except RenderError as e:
        print(f"relaymap render: error: {e}", file=sys.stderr)
        return 2
    print(f"relaymap render: {frames} frames (one per sim second) in {out}")
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="relaymap", description="Communication-constrained multi-robot exploration")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one exploration: world, central and N robots as processes")
    _scenario_flags(run)
    run.add_argument("--robots", type=positive_int, default=None, help="number of robots (default: the scenario's)")
    run.add_argument("--range", dest="range_m", type=positive_float, default=None, help="radio range in metres")
    run.add_argument("--seed", type=non_negative_int, default=1, help="random seed (default 1)")
    run.add_argument("--out", type=Path, default=None, help="results folder (default runs/<scenario>-<time>)")
    run.add_argument("--rtf", type=positive_float, default=None,
                     help="tick at this real-time factor instead of lockstep (demos; not reproducible)")
    run.add_argument("--port", type=positive_int, default=None, help="Zenoh router port (default: a free one)")
    run.add_argument("--liveness", type=positive_float, default=None,
                     help="wall seconds a node may take over one tick before the world drops it (the world's "
                          "default 20; central's planning of 30 robots on the campus takes longer)")
    run.add_argument("--log-level", default="INFO", choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    run.add_argument("--no-auth", action="store_true",
                     help="an open router without credentials or access control (to measure what they cost; "
                          "any local process may then join the run)")
    run.add_argument("--routers", type=positive_int, default=1, metavar="N",
                     help="Zenoh routers, as on N hosts (docs/deployment.md, \"Across hosts\"): the world's and "
                          "N-1 host routers (python -m protocol.router) linked to it, the team split between them "
                          "in contiguous groups, the first on the world's (default 1; the figures do not depend on it)")
    from recording.live_sink import DEFAULT_PORT as LIVE_PORT
    from recording.live_sink import live_port

    run.add_argument("--record", action="store_true",
                     help="record the run as ROS 2 topics in OUT/run.mcap, for Foxglove, rerun or ros2 bag "
                          "(docs/recording.md)")
    run.add_argument("--live", type=live_port, nargs="?", const=LIVE_PORT, default=None, metavar="PORT",
                     help=f"serve the same topics live to Foxglove over WebSocket on 127.0.0.1:PORT "
                          f"(default {LIVE_PORT})")
    add_zenoh_config(run)
    sw = sub.add_parser("sweep", help="one scenario over team sizes, ranges and seeds: a run each, and a summary")
    _scenario_flags(sw)
    sw.add_argument("--robots", type=positive_int, nargs="+", default=None,
                    help="team sizes (default: the scenario's)")
    sw.add_argument("--range", dest="range_m", type=positive_float, nargs="+", default=None,
                    help="radio ranges in metres (default: the scenario's)")
    sw.add_argument("--seeds", nargs="+", default=["1"], help="seeds and ranges of seeds, e.g. 1 2 5-10 (default 1)")
    sw.add_argument("--jobs", type=positive_int, default=1,
                    help="runs at a time (default 1; each run is 2 + N processes, and its figures do not depend on it)")
    sw.add_argument("--out", type=Path, default=None, help="sweep folder (default runs/sweep-<scenario>-<time>)")
    sw.add_argument("--resume", action="store_true", help="keep the runs of OUT that already have a result.json")
    add_zenoh_config(sw)
    ip = sub.add_parser("inprocess", help="run one exploration in one process, without Zenoh (debugging; the"
                                          " same figures as run)")
    _scenario_flags(ip)
    ip.add_argument("--robots", type=positive_int, default=None, help="number of robots (default: the scenario's)")
    ip.add_argument("--range", dest="range_m", type=positive_float, default=None, help="radio range in metres")
    ip.add_argument("--seed", type=non_negative_int, default=1, help="random seed (default 1)")
    ip.add_argument("--out", type=Path, default=None, help="write result.json, final.png and map.yaml here")
    cr = sub.add_parser("credentials", help="make a set of credentials for running the processes by hand or in"
                                            " containers: the router's dictionary and one file per process")
    cr.add_argument("--robots", type=positive_int, required=True, help="number of robots")
    cr.add_argument("--out", type=Path, required=True, help="folder for users.txt and <user>.cred (made 0700)")
    cr.add_argument("--router", dest="routers", type=router_spec, action="append", default=[], metavar="NAME=ROBOTS",
                    help="a host router (python -m protocol.router) carrying ROBOTS, e.g. hostb=2,3: also makes "
                         "router-NAME.cred and users-NAME.txt, the dictionary of its robots alone (repeatable)")
    ce = sub.add_parser("certificates", help="make a deployment's TLS certificate authority and a key and"
                                             " certificate per process, for mutual TLS across hosts")
    ce.add_argument("--robots", type=positive_int, required=True, help="number of robots")
    ce.add_argument("--out", type=Path, required=True, help="folder for ca.pem and NAME.pem / NAME.key (made 0700)")
    ce.add_argument("--router", dest="routers", type=router_name, action="append", default=[], metavar="NAME",
                    help="also a certificate for host router NAME (router-NAME.pem/.key; repeatable)")
    ce.add_argument("--host", action="append", default=None,
                    help="a host name or IP address the processes are reached at (repeatable; default "
                         "localhost and 127.0.0.1)")
    ctl = sub.add_parser("ctl", help="the operator's console for a running world: status, pause, resume, or send "
                                     "every robot home")
    ctl.add_argument("action", choices=["status", "pause", "resume", "home"],
                     help="status: iteration, coverage, live robots; pause/resume: hold and release the sim clock; "
                          "home: every robot drives back to its start and the run ends")
    where = ctl.add_mutually_exclusive_group()
    where.add_argument("--port", type=positive_int, help="the world's router port on 127.0.0.1 (relaymap run prints it)")
    where.add_argument("--connect", type=endpoint, metavar="ENDPOINT", help="the world's router endpoint, e.g. "
                                                                            "tls/world.lab:7447")
    ctl.add_argument("--credentials", type=Path, default=None, metavar="FILE",
                     help="the run's operator credentials (relaymap run: OUT/credentials/operator.cred; default: "
                          "the file named by $RELAYMAP_CREDENTIALS)")
    ctl.add_argument("--tls", type=Path, default=None, metavar="FOLDER", help="mutual TLS with the deployment's "
                                                                              "certificates (operator.pem/.key)")
    ctl.add_argument("--timeout", type=positive_float, default=10.0, help="seconds to wait for the world (default 10)")
    add_zenoh_config(ctl)
    bd = sub.add_parser("bound", help="the reach bound: the most of m_complete a team could see at all through "
                                      "relay chains of its radio (docs/algorithms.md, \"The reach bound\")")
    bd.add_argument("--scenario", default="house", help="built-in scenario (house, office, campus) or a scenario YAML")
    bd.add_argument("--source", default=None, help="x,y of the radio source, for a bare map_server YAML")
    bd.add_argument("--robots", type=positive_int, nargs="+", required=True, help="team sizes")
    bd.add_argument("--range", dest="range_m", type=positive_float, nargs="+", required=True,
                    help="radio ranges in metres")
    bd.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="set a scenario field, e.g. radio.occlusion=true (repeatable)")
    bd.add_argument("--json", action="store_true", help="also print the rows as JSON")
    rd = sub.add_parser("render", help="make an MP4 of a recorded run (relaymap run --record): one frame per"
                                       " sim second")
    rd.add_argument("run_dir", type=Path, metavar="OUT", help="the run's results folder, with run.mcap")
    rd.add_argument("--out", type=Path, default=None, help="the video file (default OUT/run.mp4)")
    args = p.parse_args(argv)
    if args.command == "ctl":
        return _ctl(ctl, args)
    if args.command == "render":
        return _render(rd, args.run_dir, args.out)
    if args.command == "credentials":
        return _credentials(args.robots, args.out, routers_of(cr, args.routers, args.robots))
    if args.command == "certificates":
        from protocol.certificates import make_deployment

        made = make_deployment(args.out, args.robots, hosts=args.host or ("localhost", "127.0.0.1"),
                               routers=args.routers)
        print(f"relaymap certificates: CA {args.out / 'ca.pem'}; for {', '.join(made)}: NAME.pem and NAME.key in "
              f"{args.out}; give each process --tls {args.out} and tls/HOST:PORT endpoints (docs/security.md)")
        return 0

    from world.scenario import ScenarioError, load_scenario

    source = None
    if args.source is not None:
        from protocol.cli import point
        try:
            source = point(args.source)
        except argparse.ArgumentTypeError as e:
            p.error(f"argument --source: {e}")
    if args.command == "bound":
        return _bound(p, args, source)
    if args.command == "sweep":
        from relaymap import sweep

        try:
            seeds = sweep.parse_seeds(args.seeds)
        except ValueError as e:
            p.error(f"argument --seeds: {e}")
        try:
            # every combination once up front, so that a bad value stops before any run starts
            combos = [(n, r) for n in (args.robots or [None]) for r in (args.range_m or [None])]
            scenarios = [load_scenario(args.scenario, robots=n, range_m=r, seed=seeds[0], source=source,
                                       overrides=args.overrides) for n, r in combos]
        except ScenarioError as e:
            print(f"relaymap: error: {e}", file=sys.stderr)
            return 2
        robots = sorted({len(sc.start_poses) for sc in scenarios})
        for n in robots:
            _check_faults(p, args, n)
        zenoh_args = _zenoh_config_args(p, args)
        ranges = sorted({sc.radio.range_m for sc in scenarios})
        out = args.out or Path("runs") / f"sweep-{scenarios[0].name}-{time.strftime('%Y%m%d-%H%M%S')}"
        runs = sweep.plan(robots, ranges, seeds)
        print(f"relaymap sweep: {scenarios[0].name}, robots {robots}, ranges {ranges} m, seeds {seeds}: "
              f"{len(runs)} runs, {args.jobs} at a time; results go to {out}", flush=True)
        from world.reach_bound import reach_bound

        bounds = {}
        for sc in scenarios:  # one per team size and range, with the command line's overrides
            b = reach_bound(sc)
            bounds[(b.robots, b.range_m)] = round(b.bound_pct, 2)
        print(f"relaymap sweep: reach bounds (docs/algorithms.md, \"The reach bound\"): "
              f"{', '.join(f'{n} robots at {r:g} m {v:.1f} %' for (n, r), v in sorted(bounds.items()))}", flush=True)
        return sweep.sweep(args.scenario, runs, out, args.jobs, [*_override_args(args), *zenoh_args], args.resume,
                           print_fn=lambda *a, **k: print(*a, flush=True), bounds=bounds)
    try:
        scenario = load_scenario(args.scenario, robots=args.robots, range_m=args.range_m, seed=args.seed,
                                 source=source, overrides=args.overrides)
    except ScenarioError as e:
        print(f"relaymap: error: {e}", file=sys.stderr)
        return 2
    if args.command == "inprocess":
        if getattr(args, "fault", []):
            p.error("argument --fault: faults signal processes; use relaymap run")
        return _in_process(scenario, args)
    _check_faults(p, args, len(scenario.start_poses))
    if args.routers > len(scenario.start_poses):
        p.error(f"argument --routers: {args.routers} routers for {len(scenario.start_poses)} robots (each router "
                f"carries at least one robot)")
    zenoh_args = _zenoh_config_args(p, args)
    out = args.out or Path("runs") / f"{scenario.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    world_args = ["--scenario", args.scenario, "--seed", str(args.seed), "--robots", str(len(scenario.start_poses))]
    if args.range_m is not None:
        world_args += ["--range", str(args.range_m)]
    if args.rtf is not None:
        world_args += ["--rtf", str(args.rtf)]
    if args.record:
        world_args += ["--record"]
    if args.live is not None:
        world_args += ["--live", str(args.live)]
    if args.liveness is not None:
        world_args += ["--liveness", str(args.liveness)]
    world_args += _override_args(args)
    from relaymap.launcher import Launcher

    print(f"relaymap: {scenario.name}, {len(scenario.start_poses)} robots, range {scenario.radio.range_m} m, "
          f"seed {args.seed}; results go to {out}", flush=True)
    return Launcher(world_args, len(scenario.start_poses), out, port=args.port, log_level=args.log_level,
                    print_fn=lambda *a, **k: print(*a, flush=True), auth=not args.no_auth,
                    zenoh_config=args.zenoh_config, routers=args.routers).run()


if __name__ == "__main__":
    sys.exit(main())
