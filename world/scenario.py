"""Scenario files: the true map, the source, robot start poses and every simulation parameter.

``load_scenario(name_or_path, ...)`` accepts a built-in name (``house``, ``office``, ``campus``), a scenario YAML, or a
bare map_server YAML plus ``source`` (defaults for everything else). Validation errors raise
``ScenarioError`` naming the file and the field path.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from mapcore.grid import FREE, UNKNOWN, GridMeta, world_to_cell
from mapcore.geodesic import distance_field
from mapcore.mapio import MapFormatError, load_map
from mapcore.poses import wrap_angle
from mapcore.traversability import clearance_m, reachable_free
from world.faults import FaultError
from world.faults import parse as parse_fault
from world.bandwidth import DEFAULT_QUEUE_BYTES
from world.burst import transition_probs
from world.odometry import OdometryNoise

# Extra clearance (m) beyond the robot radius for start poses, so no robot starts touching a wall.
START_CLEARANCE_M = 0.05


class ScenarioError(ValueError):
    """A scenario is invalid; the message names the file and the field path."""


# The world's tick (World's dt): the radio's per-tick models are validated against it.
TICK_S = 0.1
RADIO_MODELS = ("disk", "pathloss")


@dataclass(frozen=True)
class BurstSpec:
    """Gilbert-Elliott burst loss per directed link (world/burst.py); off while bad_fraction and loss_good are 0."""

    bad_fraction: float = 0.0  # long-run fraction of time a link is bad
    mean_bad_s: float = 1.0    # s, mean length of a bad period
    loss_bad: float = 0.8      # loss probability while bad
    loss_good: float = 0.0     # loss probability while good


@dataclass(frozen=True)
class PathLossSpec:
    """Log-distance path loss (world/pathloss.py), used with ``model: pathloss``."""

    exponent: float = 2.0      # path-loss exponent n
    wall_loss_db: float = 5.0  # dB per wall crossed


@dataclass(frozen=True)
class Radio:
    """The radio medium (world/radio.py). Only ``range_m`` is told to the nodes; the rest is world-only."""

    range_m: float = 4.0
    occlusion: bool = False
    drop_prob: float = 0.0
    model: str = "disk"        # disk | pathloss
    latency_s: float = 0.0     # s, per-hop latency (world/latency.py)
    jitter_s: float = 0.0      # s, uniform +/- around latency_s
    bandwidth_bps: float = 0.0  # bits/s each node may transmit, 0 = no limit (world/bandwidth.py)
    queue_bytes: int = DEFAULT_QUEUE_BYTES  # bytes a node's transmit queue holds under the limit
    burst: BurstSpec = BurstSpec()
    pathloss: PathLossSpec = PathLossSpec()


@dataclass(frozen=True)
class RobotSpec:
    radius: float = 0.2
    max_v: float = 0.26
    max_w: float = 1.82


@dataclass(frozen=True)
class LidarSpec:
    beams: int = 360
    range_min: float = 0.12
    range_max: float = 3.5
    rate_hz: float = 5.0
    sigma: float = 0.01


@dataclass(frozen=True)
class Limits:
    max_iterations: int = 100
    max_sim_time_s: float = 3600.0
    central_grace_s: float = 60.0  # the world ends a run whose central has been gone this long (sim time)


@dataclass(frozen=True)
class FrontierSpec:
    min_size_cells: int = 8


@dataclass(frozen=True)
class HierarchySpec:
    """Central's iteration loop around Algorithms 5 to 7 (docs/algorithms.md, "Deviations")."""

    max_frontier_points: int = 40       # frontier points sent down per iteration, largest frontier first
    gather_wait_s: float = 90.0         # before an iteration, how long to wait for robots without a route
    end_streak: int = 5                 # all-default iterations in a row that end a run with robots missing
    iteration_timeout_s: float = 420.0  # an iteration still waiting for completions is cut off after this
    w_r: float = 1.0                    # Algorithm 6 chain cost: weight of a relay's rank in the frontier list
    w_n: float = 1.0                    # Algorithm 6 chain cost: weight of each robot in the chain
    lost_after_s: float = 5.0           # a teammate not heard this long is lost (protocol/presence.py)
    lost_wait_s: float = 60.0           # an iteration waits this long for a lost robot that had chosen
    missing_wait_s: float = 300.0       # a team with nothing left to do waits this long for lost robots
    policy: str = "tree"                # who goes where: tree (relay tree), thesis (Algorithms 6, 7), greedy


@dataclass(frozen=True)
class DeadlinesSpec:
    """When a robot gives a goal up (agents/deadlines.py): after ``max(min_s, factor * d / max_v + slack_s)``
    for a straight-line distance d, for the hierarchy goal as a whole and for each drive toward it."""

    goal_min_s: float = 120.0
    goal_slack_s: float = 60.0
    goal_travel_factor: float = 4.0
    drive_min_s: float = 60.0
    drive_slack_s: float = 30.0
    drive_travel_factor: float = 4.0


@dataclass(frozen=True)
class SlamSpec:
    """What the robots' SLAM may use besides odometry and lidar (docs/slam.md)."""

    teammate_fixes: bool = True  # position fixes from teammates seen in the scan, along corridors


@dataclass(frozen=True)
class RobotsSpec:
    count: int = 3
    placement: str = "near_source"
    spacing_m: float = 0.6
    poses: tuple = ()


@dataclass(frozen=True, eq=False)
class Scenario:
    """A loaded scenario. ``grid``/``meta`` are the ground truth: only the world may use them."""

    name: str
    file: str
    map_file: str
    grid: np.ndarray = field(repr=False)
    meta: GridMeta
    unknown_is_solid: bool
    source: tuple
    robots: RobotsSpec
    radio: Radio
    robot: RobotSpec
    lidar: LidarSpec
    odometry: OdometryNoise
    limits: Limits
    frontiers: FrontierSpec
    start_poses: list
    seed: int
    merge: str = "known"  # how central merges maps: known start poses, or features (no start poses)
    slam: SlamSpec = SlamSpec()
    hierarchy: HierarchySpec = HierarchySpec()
    deadlines: DeadlinesSpec = DeadlinesSpec()
    faults: tuple = ()  # world.faults.Fault, injected by the world's supervisor (relaymap run)

    @property
    def n_robots(self) -> int:
        return len(self.start_poses)

    def to_dict(self) -> dict:
        """Everything but the grid itself, for logs and result files."""
        return {
            "name": self.name,
            "file": self.file,
            "map": self.map_file,
            "map_shape": list(self.grid.shape),
            "map_resolution": self.meta.resolution,
            "map_origin": [self.meta.origin_x, self.meta.origin_y],
            "unknown_is_solid": self.unknown_is_solid,
            "seed": self.seed,
            "source": list(self.source),
            "robots": {"count": self.robots.count, "placement": self.robots.placement,
                       "spacing_m": self.robots.spacing_m, "poses": [list(p) for p in self.robots.poses]},
            "start_poses": [list(p) for p in self.start_poses],
            "radio": dataclasses.asdict(self.radio),
            "robot": dataclasses.asdict(self.robot),
            "lidar": dataclasses.asdict(self.lidar),
            "odometry": dataclasses.asdict(self.odometry),
            "limits": dataclasses.asdict(self.limits),
            "frontiers": dataclasses.asdict(self.frontiers),
            "slam": dataclasses.asdict(self.slam),
            "hierarchy": dataclasses.asdict(self.hierarchy),
            "deadlines": dataclasses.asdict(self.deadlines),
            "merge": self.merge,
            "faults": [f.spec() for f in self.faults],
        }

    def public_dict(self) -> dict:
        """What central and the agents may be told: never the map, radio loss model or odometry noise."""
        return {
            "name": self.name,
            "seed": self.seed,
            "source": list(self.source),
            "n_robots": self.n_robots,
            "start_poses": [list(p) for p in self.start_poses],
            "radio": {"range_m": self.radio.range_m},
            "robot": dataclasses.asdict(self.robot),
            "lidar": dataclasses.asdict(self.lidar),
            "limits": dataclasses.asdict(self.limits),
            "frontiers": dataclasses.asdict(self.frontiers),
            "slam": dataclasses.asdict(self.slam),
            "hierarchy": dataclasses.asdict(self.hierarchy),
            "deadlines": dataclasses.asdict(self.deadlines),
        }


# ---------------------------------------------------------------- validation helpers

def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _pos_num(v):
    return (None if _is_num(v) and v > 0 else "must be a positive number"), (float(v) if _is_num(v) else v)


def _nonneg_num(v):
    return (None if _is_num(v) and v >= 0 else "must be a non-negative number"), (float(v) if _is_num(v) else v)


def _prob(v):
    return (None if _is_num(v) and 0 <= v <= 1 else "must be a number in [0, 1]"), (float(v) if _is_num(v) else v)


def _pos_int(v):
    ok = isinstance(v, int) and not isinstance(v, bool) and v > 0
    return (None if ok else "must be a positive integer"), v


def _bool(v):
    return (None if isinstance(v, bool) else "must be true or false"), v


def _prob_below_1(v):
    ok = _is_num(v) and 0 <= v < 1
    return (None if ok else "must be a number in [0, 1)"), (float(v) if _is_num(v) else v)


POLICIES = ("tree", "thesis", "greedy")  # docs/algorithms.md, "Policies"


def _policy(v):
    return (None if v in POLICIES else f"must be one of {', '.join(POLICIES)}"), v


def _radio_model(v):
    return (None if v in RADIO_MODELS else f"must be one of {', '.join(RADIO_MODELS)}"), v


# A validator may also be a (dataclass, validators) pair: a nested mapping (radio.burst.bad_fraction).
_SECTIONS = {
    "radio": (Radio, {"range_m": _pos_num, "occlusion": _bool, "drop_prob": _prob, "model": _radio_model,
                      "latency_s": _nonneg_num, "jitter_s": _nonneg_num, "bandwidth_bps": _nonneg_num,
                      "queue_bytes": _pos_int,
                      "burst": (BurstSpec, {"bad_fraction": _prob_below_1, "mean_bad_s": _pos_num,
                                            "loss_bad": _prob, "loss_good": _prob}),
                      "pathloss": (PathLossSpec, {"exponent": _pos_num, "wall_loss_db": _nonneg_num})}),
    "robot": (RobotSpec, {"radius": _pos_num, "max_v": _pos_num, "max_w": _pos_num}),
    "lidar": (LidarSpec, {"beams": _pos_int, "range_min": _nonneg_num, "range_max": _pos_num,
                          "rate_hz": _pos_num, "sigma": _nonneg_num}),
    "odometry": (OdometryNoise, {k.name: _nonneg_num for k in dataclasses.fields(OdometryNoise)}),
    "limits": (Limits, {"max_iterations": _pos_int, "max_sim_time_s": _pos_num, "central_grace_s": _pos_num}),
    "frontiers": (FrontierSpec, {"min_size_cells": _pos_int}),
    "slam": (SlamSpec, {"teammate_fixes": _bool}),
    "hierarchy": (HierarchySpec, {"max_frontier_points": _pos_int, "gather_wait_s": _nonneg_num, "end_streak": _pos_int,
                                  "iteration_timeout_s": _pos_num, "w_r": _nonneg_num, "w_n": _nonneg_num,
                                  "lost_after_s": _pos_num, "lost_wait_s": _nonneg_num,
                                  "missing_wait_s": _nonneg_num, "policy": _policy}),
    "deadlines": (DeadlinesSpec, {k.name: _pos_num for k in dataclasses.fields(DeadlinesSpec)}),
}
_TOP_KEYS = {"name", "description", "map", "unknown_is_solid", "source", "robots", "merge", "faults", *_SECTIONS}
MERGE_MODES = ("known", "features")


class _Ctx:
    def __init__(self, label: str):
        self.label = label
        self.overridden: set[str] = set()  # field paths given by --set

    def fail(self, path: str, msg: str):
        where = f"{path} (--set)" if path in self.overridden else path
        raise ScenarioError(f"scenario {self.label}: {where}: {msg}")

    def check(self, path: str, value, validator):
        err, out = validator(value)
        if err:
            self.fail(path, f"{err}, got {value!r}")
        return out

    def mapping(self, path: str, value) -> dict:
        if value is None:
            return {}
        if not isinstance(value, dict):
            self.fail(path, f"must be a mapping, got {value!r}")
        return value

    def no_unknown(self, path: str, d: dict, allowed) -> None:
        extra = sorted(str(k) for k in d if k not in allowed)
        if extra:
            where = f"{path}.{extra[0]}" if path else extra[0]
            self.fail(where, f"unknown key (allowed: {', '.join(sorted(allowed))})")

    def xy(self, path: str, v, n: int = 2) -> tuple:
        if not isinstance(v, (list, tuple)) or len(v) != n or not all(_is_num(a) for a in v):
            self.fail(path, f"must be a list of {n} numbers, got {v!r}")
        return tuple(float(a) for a in v)


def _mapping_of(ctx: _Ctx, path: str, raw, cls, validators) -> object:
    d = ctx.mapping(path, raw)
    ctx.no_unknown(path, d, validators)
    vals = {}
    for k, v in d.items():
        val = validators[k]
        vals[k] = _mapping_of(ctx, f"{path}.{k}", v, *val) if isinstance(val, tuple) else ctx.check(f"{path}.{k}", v, val)
    return cls(**vals)


def _section(ctx: _Ctx, name: str, raw) -> object:
    obj = _mapping_of(ctx, name, raw, *_SECTIONS[name])
    if name == "lidar" and obj.range_min >= obj.range_max:
        ctx.fail("lidar.range_min", f"must be less than lidar.range_max ({obj.range_max}), got {obj.range_min}")
    if name == "radio":
        _check_radio(ctx, obj)
    return obj


def _check_radio(ctx: _Ctx, r: Radio) -> None:
    """What the radio's fields must satisfy together."""
    if r.jitter_s > r.latency_s:
        ctx.fail("radio.jitter_s", f"must not exceed radio.latency_s ({r.latency_s}), got {r.jitter_s}")
    if r.model == "pathloss" and r.occlusion:
        ctx.fail("radio.occlusion", "must be false with radio.model pathloss (walls cost radio.pathloss.wall_loss_db)")
    b = r.burst
    if b.bad_fraction > 0:
        if b.mean_bad_s < TICK_S:
            ctx.fail("radio.burst.mean_bad_s", f"must be at least one tick ({TICK_S} s), got {b.mean_bad_s}")
        try:
            transition_probs(b.bad_fraction, b.mean_bad_s, TICK_S)
        except ValueError:
            ctx.fail("radio.burst.bad_fraction", f"{b.bad_fraction} with bad periods of {b.mean_bad_s} s would need "
                                                 f"good periods shorter than a tick ({TICK_S} s)")


def _on_free(grid: np.ndarray, meta: GridMeta, x: float, y: float) -> bool:
    r, c = world_to_cell(meta, x, y)
    return 0 <= r < grid.shape[0] and 0 <= c < grid.shape[1] and grid[r, c] == FREE


# ---------------------------------------------------------------- placement

def place_robots(grid: np.ndarray, meta: GridMeta, source, n: int, spacing_m: float, radius: float) -> list:
    """n start poses on free cells near ``source``, deterministic.

    Poses are cell centres reachable from the source by a robot of ``radius``, clear of solid cells by
    radius + 0.05 m, at least ``spacing_m`` from the source and from each other, chosen nearest first
    along the free space, each facing away from the source. Raises ScenarioError if n do not fit.
    """
    if n <= 0:
        return []
    sx, sy = float(source[0]), float(source[1])
    reach = reachable_free(grid, meta, (sx, sy), radius)
    if not reach.any():
        raise ScenarioError(f"robots: no free space around the source ({sx}, {sy}) fits a robot of radius {radius}")
    # The geodesic starts from the reachable cell nearest to the source (the source cell when clear).
    dist = distance_field(reach, world_to_cell(meta, sx, sy), meta.resolution, corner_cutting=True).dist
    ok = reach & (clearance_m(grid, meta) > radius + START_CLEARANCE_M) & np.isfinite(dist)
    cr, cc2 = np.nonzero(ok)
    xs = meta.origin_x + (cc2 + 0.5) * meta.resolution
    ys = meta.origin_y + (cr + 0.5) * meta.resolution
    far = np.hypot(xs - sx, ys - sy) >= spacing_m - 1e-9
    cr, cc2, xs, ys = cr[far], cc2[far], xs[far], ys[far]
    order = np.lexsort((cc2, cr, dist[cr, cc2]))
    chosen: list[tuple[float, float]] = []
    for i in order:
        x, y = float(xs[i]), float(ys[i])
        if all((x - px) ** 2 + (y - py) ** 2 >= spacing_m ** 2 - 1e-9 for px, py in chosen):
            chosen.append((x, y))
            if len(chosen) == n:
                break
    if len(chosen) < n:
        raise ScenarioError(f"robots: only {len(chosen)} of {n} robots fit near the source ({sx}, {sy}) "
                            f"with spacing {spacing_m} m and radius {radius} m")
    # Rounding hides float noise of cell-centre arithmetic in logs and result files.
    return [(round(x, 6), round(y, 6), round(wrap_angle(math.atan2(y - sy, x - sx)), 9)) for x, y in chosen]


# ---------------------------------------------------------------- loading

def builtin_dir() -> Path:
    import scenarios

    return Path(scenarios.__file__).resolve().parent


def builtin_names() -> list[str]:
    return sorted(p.stem for p in builtin_dir().glob("*.yaml") if not p.stem.endswith("_map"))


def _resolve(name_or_path: str) -> Path:
    p = Path(name_or_path)
    if p.is_file():
        return p
    s = str(name_or_path)
    if "/" not in s and "\\" not in s and not s.endswith((".yaml", ".yml")):
        cand = builtin_dir() / f"{s}.yaml"
        if cand.is_file():
            return cand
        raise ScenarioError(f"scenario {s}: not a built-in scenario (built-in: {', '.join(builtin_names())}) "
                            f"and no such file")
    raise ScenarioError(f"scenario {s}: file not found")


def parse_override(item: str) -> tuple[tuple[str, ...], object]:
    """``"radio.burst.bad_fraction=0.2"`` -> (("radio", "burst", "bad_fraction"), 0.2): a field path and
    a value read as YAML (``0.1``, ``true``, ``pathloss``, ``[1, 2]``). Raises ScenarioError."""
    key, sep, text = str(item).partition("=")
    parts = tuple(p.strip() for p in key.split("."))
    if not sep or not all(parts):
        raise ScenarioError(f"--set {item!r}: expected SECTION.KEY=VALUE, e.g. radio.latency_s=0.1")
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise ScenarioError(f"--set {item!r}: the value is not valid YAML: {e}") from None
    return parts, value


def _apply_overrides(ctx: _Ctx, doc: dict, overrides) -> dict:
    """``doc`` with each ``--set`` field path set to its value (later ones win); validation follows."""
    for item in overrides:
        parts, value = parse_override(item)
        node = doc
        for i, k in enumerate(parts[:-1]):
            sub = node.get(k)
            if sub is None:
                sub = node[k] = {}
            elif not isinstance(sub, dict):
                ctx.overridden.add(".".join(parts[:i + 1]))
                ctx.fail(".".join(parts[:i + 1]), f"is not a mapping, so {'.'.join(parts)} cannot be set")
            node = sub
        node[parts[-1]] = value
        ctx.overridden.add(".".join(parts))
    return doc


def load_scenario(name_or_path: str, robots: int | None = None, range_m: float | None = None, seed: int = 1,
                  source: tuple | None = None, overrides=()) -> Scenario:
    """Load and validate a scenario; ``robots``, ``range_m`` and ``source`` override the file, and so does
    each ``overrides`` item ``"SECTION.KEY=VALUE"`` (``--set``: any field, validated as in the file; the
    three arguments win over it)."""
    path = _resolve(str(name_or_path))
    ctx = _Ctx(path.name)
    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise ScenarioError(f"scenario {path.name}: cannot read: {e}") from e
    except yaml.YAMLError as e:
        raise ScenarioError(f"scenario {path.name}: not valid YAML: {e}") from e
    if not isinstance(doc, dict):
        raise ScenarioError(f"scenario {path.name}: expected a mapping of fields, got {type(doc).__name__}")
    if not isinstance(seed, int) or isinstance(seed, bool):
        ctx.fail("seed", f"must be an integer, got {seed!r}")

    if "image" in doc and "map" not in doc:
        # A bare map_server file: everything but the map and the source takes its default.
        if source is None:
            ctx.fail("source", "required when loading a bare map file (give source=(x, y))")
        doc = {"name": path.stem, "map": path.name, "source": list(source)}
        source = None
    doc = _apply_overrides(ctx, doc, overrides or ())
    ctx.no_unknown("", doc, _TOP_KEYS)

    name = doc.get("name", path.stem)
    if not isinstance(name, str) or not name:
        ctx.fail("name", f"must be a non-empty string, got {name!r}")
    if "description" in doc and not isinstance(doc["description"], str):
        ctx.fail("description", f"must be a string, got {doc['description']!r}")
    if "map" not in doc:
        ctx.fail("map", "required field missing")
    map_rel = doc["map"]
    if not isinstance(map_rel, str) or not map_rel:
        ctx.fail("map", f"must be a path to a map_server yaml, got {map_rel!r}")
    map_path = Path(map_rel) if Path(map_rel).is_absolute() else path.parent / map_rel
    if not map_path.is_file():
        ctx.fail("map", f"file not found: {map_path}")
    try:
        grid, meta = load_map(map_path)
    except MapFormatError as e:
        ctx.fail("map", str(e))
    unknown_is_solid = ctx.check("unknown_is_solid", doc.get("unknown_is_solid", True), _bool)
    if not unknown_is_solid:
        # The grid is the world's truth: unknown cells that are not solid are open floor.
        grid = grid.copy()
        grid[grid == UNKNOWN] = FREE

    if source is not None:
        src = ctx.xy("source (override)", source)
    elif "source" in doc:
        src = ctx.xy("source", doc["source"])
    else:
        ctx.fail("source", "required field missing")
    if not _on_free(grid, meta, *src):
        ctx.fail("source", f"{list(src)} is not on a free cell of the map")

    merge = doc.get("merge", "known")
    if merge not in MERGE_MODES:
        ctx.fail("merge", f"must be one of {', '.join(MERGE_MODES)}, got {merge!r}")
    sections = {k: _section(ctx, k, doc.get(k)) for k in _SECTIONS}
    if range_m is not None:
        err, _ = _pos_num(range_m)
        if err:
            ctx.fail("radio.range_m (override)", f"{err}, got {range_m!r}")
        sections["radio"] = dataclasses.replace(sections["radio"], range_m=float(range_m))

    rspec = _robots(ctx, doc.get("robots"), grid, meta)
    if robots is not None:
        err, _ = _pos_int(robots)
        if err:
            ctx.fail("robots.count (override)", f"{err}, got {robots!r}")
        if rspec.placement == "explicit" and robots > len(rspec.poses):
            ctx.fail("robots.count (override)",
                     f"{robots} robots asked for but robots.poses lists only {len(rspec.poses)}")
        rspec = dataclasses.replace(rspec, count=robots)
    if rspec.placement == "explicit":
        starts = [tuple(p) for p in rspec.poses[:rspec.count]]
    else:
        try:
            starts = place_robots(grid, meta, src, rspec.count, rspec.spacing_m, sections["robot"].radius)
        except ScenarioError as e:
            raise ScenarioError(f"scenario {ctx.label}: {e}") from None

    return Scenario(name=name, file=str(path), map_file=str(map_path), grid=grid, meta=meta,
                    unknown_is_solid=unknown_is_solid, source=src, robots=rspec, start_poses=starts, seed=seed,
                    merge=merge, faults=_faults(ctx, doc.get("faults"), rspec.count), **sections)


def _faults(ctx: _Ctx, raw, robots: int) -> tuple:
    """The scenario's ``faults:`` list of fault specs (world/faults.py)."""
    if raw is None:
        return ()
    if not isinstance(raw, list):
        ctx.fail("faults", f"must be a list of fault specs such as kill:robot2@120s, got {raw!r}")
    out = []
    for i, spec in enumerate(raw):
        try:
            out.append(parse_fault(spec, robots))
        except FaultError as e:
            ctx.fail(f"faults[{i}]", str(e))
    return tuple(out)


def _robots(ctx: _Ctx, raw, grid: np.ndarray, meta: GridMeta) -> RobotsSpec:
    d = ctx.mapping("robots", raw)
    ctx.no_unknown("robots", d, {"count", "placement", "spacing_m", "poses"})
    placement = d.get("placement", "near_source")
    if placement not in ("near_source", "explicit"):
        ctx.fail("robots.placement", f"must be near_source or explicit, got {placement!r}")
    spacing = ctx.check("robots.spacing_m", d.get("spacing_m", RobotsSpec.spacing_m), _pos_num)
    poses: tuple = ()
    if placement == "explicit":
        raw_poses = d.get("poses")
        if not isinstance(raw_poses, list) or not raw_poses:
            ctx.fail("robots.poses", f"must be a non-empty list of [x, y, theta] with placement explicit, "
                                     f"got {raw_poses!r}")
        out = []
        for i, p in enumerate(raw_poses):
            x, y, th = ctx.xy(f"robots.poses[{i}]", p, 3)
            if not _on_free(grid, meta, x, y):
                ctx.fail(f"robots.poses[{i}]", f"({x}, {y}) is not on a free cell of the map")
            out.append((x, y, wrap_angle(th)))
        poses = tuple(out)
    elif "poses" in d:
        ctx.fail("robots.poses", "only allowed with placement: explicit")
    count = ctx.check("robots.count", d.get("count", len(poses) or RobotsSpec.count), _pos_int)
    if placement == "explicit" and count != len(poses):
        ctx.fail("robots.count", f"must equal the number of robots.poses ({len(poses)}), got {count}")
    return RobotsSpec(count=count, placement=placement, spacing_m=spacing, poses=poses)
