"""Wire messages (schema version ``codec.VERSION``). Field validators are the schema.

Sim plane: Tick, RxBatch, Sensors, Cmd, TxBatch. Radio plane: Frame (link layer) carrying one of
MapUpdate, FrontierList, PassDown, Completion, Ack as payload. Eval/control plane: EvalMap,
EvalIteration, EvalStats, EvalEstimate, EvalTeamEvent, End, Shutdown.
"""
from __future__ import annotations

import dataclasses

from mapcore.choice import FrontierPoint
from protocol.codec import (BOOL, BYTES, FINITE, FLOAT, INT, STR, dict_of, floats, list_of, message,
                            optional)

MAX_FRAMES_PER_TICK = 4096
MAX_FRAME_BYTES = 512 * 1024

# ---------------------------------------------------------------- sim plane


@message("tick", tick=INT, t=FINITE)
class Tick:
    """The world's clock: tick ``tick`` begins at sim time ``t``."""

    tick: int
    t: float


@message("working", tick=INT)
class Working:
    """A node is still computing its reply to ``tick`` (sent every few wall seconds while it does): the
    world keeps waiting for it instead of dropping it as silent. Central's plan on a large map can take
    longer than the world's liveness."""

    tick: int


@message("rx", tick=INT, frames=list_of(BYTES, MAX_FRAMES_PER_TICK))
class RxBatch:
    """The radio frames the world delivers to one node at the start of a tick (possibly none)."""

    tick: int
    frames: list


@message("sensors", tick=INT, t=FINITE, odom=floats(3), scan=optional(BYTES))
class Sensors:
    """A robot's own sensors: odometry pose (robot frame) and, every lidar period, float32 ranges."""

    tick: int
    t: float
    odom: tuple
    scan: bytes | None


@message("cmd", tick=INT, v=FINITE, w=FINITE)
class Cmd:
    tick: int
    v: float
    w: float


@message("tx", tick=INT, frames=list_of(BYTES, MAX_FRAMES_PER_TICK))
class TxBatch:
    """The frames a node transmits in a tick. Always sent, also empty: it tells the world the node is done."""

    tick: int
    frames: list


# ---------------------------------------------------------------- radio plane

KIND_BEACON = "beacon"
KIND_DATA = "data"
BROADCAST = -1


@message("frame", src=INT, dst=INT, kind=STR, origin=INT, target=INT, seq=INT, ttl=INT, hops=INT,
         ptype=STR, payload=BYTES)
class Frame:
    """Link-layer radio frame.

    ``src``/``dst`` are this hop's sender and receiver (``dst = -1``: broadcast). ``origin``/``target``
    are the end points, ``seq`` the origin's sequence number, ``hops`` the links traversed including
    this one, ``ptype`` the payload type (for accounting), ``payload`` an encoded payload message.
    """

    src: int
    dst: int
    kind: str
    origin: int
    target: int
    seq: int
    ttl: int
    hops: int
    ptype: str
    payload: bytes


@message("map", robot=INT, version=INT, t=FINITE, rows=INT, cols=INT, resolution=FINITE,
         origin=floats(2), cells=BYTES)
class MapUpdate:
    """A robot's occupancy grid in its own frame, cropped to its known area; cells = zlib(int8)."""

    robot: int
    version: int
    t: float
    rows: int
    cols: int
    resolution: float
    origin: tuple
    cells: bytes


FRONTIER_POINT = list_of(FLOAT, 4096)  # [x, y, size, geo_dist (-1 unknown), px0, py0, px1, py1, ...]


def points_from_rows(rows) -> list[FrontierPoint]:
    """A FrontierList's ``points`` as Algorithm 6's frontier points (rows too short or odd are skipped)."""
    out = []
    for p in rows:
        if len(p) < 4 or len(p) % 2:
            continue
        path = [(p[i], p[i + 1]) for i in range(4, len(p), 2)]
        out.append(FrontierPoint(p[0], p[1], int(p[2]), None if p[3] < 0 else p[3], path))
    return out


def rows_from_points(points: list[FrontierPoint]) -> list[list[float]]:
    """Frontier points as a FrontierList's ``points`` rows (the inverse of ``points_from_rows``)."""
    out = []
    for fp in points:
        row = [fp.x, fp.y, float(fp.size), -1.0 if fp.geo_dist is None else fp.geo_dist]
        for x, y in fp.path:
            row += [x, y]
        out.append(row)
    return out


@message("frontiers", iteration=INT, revision=INT, order=list_of(INT, 1024), source=floats(2), range_m=FINITE,
         points=list_of(FRONTIER_POINT, 4096), transforms=dict_of(INT, floats(3)), w_r=FINITE,
         w_n=FINITE)
class FrontierList:
    """Algorithm 6 input: the frontier list (common frame), the hierarchy order and robot transforms.
    ``revision`` counts central's re-plans of the iteration after a robot of its order was lost
    (central/replan.py); a robot takes the newest revision of the newest iteration."""

    iteration: int
    revision: int
    order: list
    source: tuple
    range_m: float
    points: list
    transforms: dict
    w_r: float
    w_n: float


@message("choice_report", iteration=INT, revision=INT, robot=INT, kind=STR)
class ChoiceReport:
    """A robot tells central it chose (Algorithm 6) from the lists of this iteration's revision, and so
    has handed them down: a robot lost after that is not re-planned around (central/replan.py)."""

    iteration: int
    revision: int
    robot: int
    kind: str


@message("passdown", iteration=INT, revision=INT, poses=list_of(floats(2), 1024), kinds=list_of(STR, 1024))
class PassDown:
    """Algorithm 6/7: the PassDownPathList for the next robot (common frame), of the same revision as
    the FrontierList it goes with. A central-planned policy (relay tree, greedy) hands every robot of the
    order its post this way, one pose each in order, and ``kinds`` says what each pose is (a view, a
    relay post, a hold); Algorithm 6's relays have no kinds."""

    iteration: int
    revision: int
    poses: list
    kinds: list = dataclasses.field(default_factory=list)


@message("completion", iteration=INT, robot=INT, status=STR, kind=STR, map_version=INT,
         goal=floats(2))
class Completion:
    """A robot finished its goal for ``iteration`` ("arrived" or "failed"); ``kind`` is its choice."""

    iteration: int
    robot: int
    status: str
    kind: str
    map_version: int
    goal: tuple


@message("beacon_info", x=FINITE, y=FINITE, moving=BOOL, path=list_of(FINITE, 64), speed=FINITE, drift_m=FINITE,
         t=FINITE, heading=FINITE)
class BeaconInfo:
    """What a robot says about itself in its beacons (common frame): its estimated position, whether it
    is driving to a goal, the next metres of its path as [x0, y0, x1, y1, ...], its speed (m/s), its
    travel since its scan matcher last fixed its position fully (m; how far its estimate may have
    drifted), and the sim time and heading (rad) of that estimate, so that a listener can carry a moving
    robot's position forward to its own scan.
    """

    x: float
    y: float
    moving: bool
    path: list
    speed: float = 0.0
    drift_m: float = 0.0
    t: float = 0.0
    heading: float = 0.0


MAX_ROUTE_ENTRIES = 4096


@message("beacon_vector", info=BYTES, brief=BYTES, origins=list_of(INT, MAX_ROUTE_ENTRIES),
         seqs=list_of(INT, MAX_ROUTE_ENTRIES), hops=list_of(INT, MAX_ROUTE_ENTRIES),
         briefs=list_of(BYTES, MAX_ROUTE_ENTRIES))
class BeaconVector:
    """A beacon's payload (protocol/routing.py): the sender's ``info`` for its neighbours (a robot's
    ``BeaconInfo``), its ``brief`` for the rest of the team (the same without the path), and its distance
    vector: for each origin it has a fresh route to, the newest sequence number it heard of it, its hops
    to it, and that origin's brief. The four lists run in parallel."""

    info: bytes
    brief: bytes
    origins: list
    seqs: list
    hops: list
    briefs: list


@message("placement", transforms=dict_of(INT, floats(3)))
class Placement:
    """Central tells the robots where their frames sit in the common frame (known start poses)."""

    transforms: dict


@message("ack", seq=INT)
class Ack:
    """End-to-end acknowledgement of the origin's data frame ``seq``."""

    seq: int


# ---------------------------------------------------------------- eval / control plane


@message("eval_map", iteration=INT, t=FINITE, rows=INT, cols=INT, resolution=FINITE, origin=floats(2),
         cells=BYTES, final=BOOL)
class EvalMap:
    """Central's merged map after an iteration, for the evaluator only."""

    iteration: int
    t: float
    rows: int
    cols: int
    resolution: float
    origin: tuple
    cells: bytes
    final: bool


@message("eval_iteration", iteration=INT, t=FINITE, frontiers=INT, choices=dict_of(INT, STR))
class EvalIteration:
    iteration: int
    t: float
    frontiers: int
    choices: dict


@message("eval_team", node=INT, t=FINITE, about=INT, event=STR, detail=STR)
class EvalTeamEvent:
    """What a node noticed of its team, for the evaluator's ``faults``: ``event`` "lost" (``about`` not
    heard for the loss timeout), "back" (heard again) or "replan" (central re-planned an iteration;
    ``detail`` says how)."""

    node: int
    t: float
    about: int
    event: str
    detail: str


@message("eval_stats", node=INT, rejected=dict_of(STR, INT), max_hops=INT, delivered=INT,
         extra=dict_of(STR, FLOAT))
class EvalStats:
    """A node's counters: rejected frames by reason, most hops of a delivered frame, and extras."""

    node: int
    rejected: dict
    max_hops: int
    delivered: int
    extra: dict


@message("eval_truth", tick=INT, t=FINITE, poses=dict_of(INT, floats(3)))
class EvalTruth:
    """The world's true robot poses (world frame), for evaluators and viewers only."""

    tick: int
    t: float
    poses: dict


@message("eval_placement", t=FINITE, transforms=dict_of(INT, floats(3)))
class EvalPlacement:
    """Central's current transforms of the robots' frames into the common frame, for the evaluator."""

    t: float
    transforms: dict


@message("eval_estimate", robot=INT, tick=INT, pose=floats(3))
class EvalEstimate:
    """A robot's own pose estimate (robot frame), reported to the evaluator only."""

    robot: int
    tick: int
    pose: tuple


@message("end", reason=STR, iteration=INT, t=FINITE, within_reach=INT, unobservable=INT)
class End:
    """Central ends the run. ``within_reach``: unknown cells of the merged map that a lidar sees from a
    place a chain of the team reaches (central/tree_policy.py), at the end; ``unobservable``: cells left
    out of that after views in vain; -1 when not computed."""

    reason: str
    iteration: int
    t: float
    within_reach: int = -1
    unobservable: int = -1


@message("operator_command", command=STR)
class OperatorCommand:
    """The operator's request to the world (relaymap ctl): one of ``OPERATOR_COMMANDS``."""

    command: str


OPERATOR_COMMANDS = ("status", "pause", "resume", "home")


@message("operator_status", ok=BOOL, detail=STR, scenario=STR, sim_time_s=FINITE, tick=INT, iteration=INT,
         coverage_pct=FINITE, live=list_of(INT, max_len=10_000), robots=list_of(INT, max_len=10_000), paused=BOOL,
         home_at_s=optional(FINITE), ended=optional(STR))
class OperatorStatus:
    """The world's answer to an OperatorCommand: whether it was taken (``detail`` says what happened or
    why not), and the run as it stands: sim time, iteration, coverage of central's last merged map, the
    robots live in the lockstep, whether the clock is held, and when the team was sent home."""

    ok: bool
    detail: str
    scenario: str
    sim_time_s: float
    tick: int
    iteration: int
    coverage_pct: float
    live: list
    robots: list
    paused: bool
    home_at_s: float | None
    ended: str | None


@message("home", t=FINITE)
class Home:
    """Go home: from the world to central at the operator's request (``control/home``), and from
    central to every robot over the radio (payload type "home"). ``t``: the sim time it was given."""

    t: float


@message("paused", t=FINITE)
class Paused:
    """The world holds the clock at sim time ``t`` (the operator paused the run); sent every few wall
    seconds while it does, so that a node waiting for the next tick knows the world is there."""

    t: float


@message("starting", phase=STR, detail=STR)
class Starting:
    """The world is up but not ticking yet: ``phase`` is ``preparing`` (slow work on the map, such as the
    evaluation mask) or ``waiting`` (for the other nodes to come up), ``detail`` says how far it got.
    Sent every few wall seconds until the first tick, so that a node measures the world's silence, not
    a fixed start-up time (issue 21: a campus-size map takes longer to prepare than any fixed wait)."""

    phase: str
    detail: str


@message("shutdown", reason=STR)
class Shutdown:
    """The world tells every process to exit."""

    reason: str


# ---------------------------------------------------------------- configuration (from the world at start-up)


@message("robot_config", robot=INT, radius=FINITE, max_v=FINITE, max_w=FINITE, lidar_beams=INT,
         lidar_range_max=FINITE, dt=FINITE, teammate_fixes=BOOL, lost_after_s=FINITE, goal_min_s=FINITE,
         goal_slack_s=FINITE, goal_travel_factor=FINITE, drive_min_s=FINITE, drive_slack_s=FINITE,
         drive_travel_factor=FINITE)
class RobotConfig:
    """What a robot's own hardware description would say: footprint, speed limits, lidar; whether its
    SLAM may take position fixes from teammates it sees (docs/slam.md, "Method", step 7); and when it
    gives a goal up (the scenario's ``deadlines`` section, agents/deadlines.py)."""

    robot: int
    radius: float
    max_v: float
    max_w: float
    lidar_beams: int
    lidar_range_max: float
    dt: float
    teammate_fixes: bool
    lost_after_s: float  # a teammate not heard this long is lost (protocol/presence.py)
    goal_min_s: float
    goal_slack_s: float
    goal_travel_factor: float
    drive_min_s: float
    drive_slack_s: float
    drive_travel_factor: float


@message("mission_config", source=floats(2), robots=list_of(INT, 1024), start_poses=dict_of(INT, floats(3)),
         range_m=FINITE, max_iterations=INT, max_sim_time_s=FINITE, min_frontier_cells=INT,
         robot_radius=FINITE, merge=STR, dt=FINITE, w_r=FINITE, w_n=FINITE, max_frontier_points=INT,
         gather_wait_s=FINITE, end_streak=INT, iteration_timeout_s=FINITE, max_map_side_m=FINITE,
         lost_after_s=FINITE, lost_wait_s=FINITE, missing_wait_s=FINITE, policy=STR, lidar_range_m=FINITE,
         occlusion=BOOL)
class MissionConfig:
    """What central's mission file says: where it stands, the team, known start poses, radio range, caps,
    and the timing of its iterations (the scenario's ``hierarchy`` section). ``max_map_side_m`` bounds a
    map it accepts from a robot: the building's size, not its plan."""

    source: tuple
    robots: list
    start_poses: dict
    range_m: float
    max_iterations: int
    max_sim_time_s: float
    min_frontier_cells: int
    robot_radius: float
    merge: str
    dt: float
    w_r: float
    w_n: float
    max_frontier_points: int
    gather_wait_s: float
    end_streak: int
    iteration_timeout_s: float
    max_map_side_m: float
    lost_after_s: float  # a robot not heard this long is lost (protocol/presence.py)
    lost_wait_s: float  # how long an iteration waits for a lost robot that had chosen its goal
    missing_wait_s: float  # a team with nothing left to do waits this long for lost robots before ending
    policy: str = "tree"  # who goes where (docs/algorithms.md, "Policies"): tree, thesis or greedy
    lidar_range_m: float = 3.5  # what a viewpoint sees (the relay-tree policy)
    occlusion: bool = False  # radio hops need line of sight (the relay-tree policy plans them so)
