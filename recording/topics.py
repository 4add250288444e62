"""The run as ROS 2 topics: what each topic carries and in which frame; one builder for every sink.

Every topic is in the frame "map" (the scenario's world frame) except the scans, which are in
"robotK/base_link" (placed by /tf). Stamps and log times are sim time. A sink (recording/mcap_sink.py,
recording/live_sink.py) says which topics it wants now; a message nobody wants is not even built, so a
live view nobody watches costs the run next to nothing.

Streams (poses, tf, scans) matter only as they come; a state topic (maps, markers, iterations) holds
until its next message, and a live viewer that subscribes late gets its latest message at once.
"""
from __future__ import annotations

import json

from recording import messages as m
from recording.encoding import Encoders

MAP_FRAME = "map"
POSE, TF, SCAN = "geometry_msgs/PoseStamped", "tf2_msgs/TFMessage", "sensor_msgs/LaserScan"
GRID, MARKERS, STRING = "nav_msgs/OccupancyGrid", "visualization_msgs/MarkerArray", "std_msgs/String"

# colours (r, g, b, a)
LINK_RGBA = (0.1, 0.6, 1.0, 0.8)
FRONTIER_RGBA = (1.0, 0.55, 0.0, 0.9)
GOAL_RGBA = (0.9, 0.1, 0.5, 0.9)
PATH_RGBA = (0.2, 0.8, 0.2, 0.9)
CHAIN_RGBA = (0.6, 0.2, 0.9, 0.9)


def base_link(robot: int) -> str:
    return f"robot{robot}/base_link"


class Sink:
    """Where messages go: ``wants`` is asked before a message is built, ``write`` gets it encoded."""

    def wants(self, topic: str, schema: str, state: bool) -> bool:
        return True

    def write(self, topic: str, schema: str, data: bytes, t: float, state: bool) -> None:
        raise NotImplementedError

    def close(self) -> None:
        pass


class Topics:
    """Builds each topic's messages from plain data (poses (x, y, theta) in the map frame, sim seconds)
    and hands them, CDR-encoded, to every sink that wants them."""

    def __init__(self, sinks: list[Sink]):
        self.sinks = sinks
        self.enc = Encoders()

    def _log(self, topic: str, schema: str, t: float, build, state: bool = False) -> None:
        takers = [s for s in self.sinks if s.wants(topic, schema, state)]
        if not takers:
            return
        data = self.enc.encode(schema, build())
        for s in takers:
            s.write(topic, schema, data, t, state)

    # ---------------------------------------------------------------- streams

    def true_poses(self, t: float, poses: dict[int, tuple]) -> None:
        """Each robot's true pose, and /tf map -> robotK/base_link from it (so viewers can place the scans)."""
        for r, p in sorted(poses.items()):
            self._log(f"/robot{r}/pose/true", POSE, t, lambda p=p: m.pose_stamped(t, MAP_FRAME, p))
        self._log("/tf", TF, t, lambda: m.tf_message(t, MAP_FRAME, {base_link(r): p for r, p in sorted(poses.items())}))

    def estimate(self, t: float, robot: int, p: tuple) -> None:
        """A robot's own pose estimate, already placed in the map frame."""
        self._log(f"/robot{robot}/pose/estimate", POSE, t, lambda: m.pose_stamped(t, MAP_FRAME, p))

    def scan(self, t: float, robot: int, ranges, range_min: float, range_max: float, scan_time: float) -> None:
        self._log(f"/robot{robot}/scan", SCAN, t,
                  lambda: m.laser_scan(t, base_link(robot), ranges, range_min, range_max, scan_time))

    # ---------------------------------------------------------------- state

    def merged_map(self, t: float, grid, resolution: float, origin_xy) -> None:
        self._log("/map", GRID, t, lambda: m.occupancy_grid(t, MAP_FRAME, grid, resolution,
                                                             (origin_xy[0], origin_xy[1], 0.0)), state=True)

    def robot_map(self, t: float, robot: int, grid, resolution: float, origin_pose) -> None:
        """A robot's own map; ``origin_pose`` places its cell (0, 0) corner in the map frame."""
        self._log(f"/robot{robot}/map", GRID, t,
                  lambda: m.occupancy_grid(t, MAP_FRAME, grid, resolution, origin_pose), state=True)

    def links(self, t: float, segments: list[tuple]) -> None:
        """The radio links that can carry a frame now, as ((x0, y0), (x1, y1)) pairs."""
        def build():
            pts = [p for seg in segments for p in seg]
            return m.marker_array(t, MAP_FRAME, [m.marker(t, MAP_FRAME, "links", 0, m.LINE_LIST, pts, LINK_RGBA, 0.04)]
                                  if pts else [])
        self._log("/radio/links", MARKERS, t, build, state=True)

    def frontiers(self, t: float, points: list[tuple]) -> None:
        """Central's frontier list of the iteration, (x, y, size) in list order (its rank as the label)."""
        def build():
            marks = [m.marker(t, MAP_FRAME, "frontiers", 0, m.SPHERE_LIST, [(x, y) for x, y, _ in points],
                              FRONTIER_RGBA, 0.25)] if points else []
            marks += [m.marker(t, MAP_FRAME, "frontier_rank", i + 1, m.TEXT_VIEW_FACING, [], FRONTIER_RGBA, 0.3,
                               text=str(i)) | {"pose": m.pose((x, y + 0.3, 0.0))}
                      for i, (x, y, _) in enumerate(points)]
            return m.marker_array(t, MAP_FRAME, marks)
        self._log("/frontiers", MARKERS, t, build, state=True)

    def goals(self, t: float, goals: dict[int, tuple], paths: dict[int, list[tuple]]) -> None:
        """Each robot's last goal (from its completion) and the path ahead it states in its beacons."""
        def build():
            marks = [m.marker(t, MAP_FRAME, "goals", r, m.SPHERE_LIST, [g], GOAL_RGBA, 0.3)
                     for r, g in sorted(goals.items())]
            marks += [m.marker(t, MAP_FRAME, "paths", r, m.LINE_STRIP, pts, PATH_RGBA, 0.05)
                      for r, pts in sorted(paths.items()) if len(pts) >= 2]
            return m.marker_array(t, MAP_FRAME, marks)
        self._log("/goals", MARKERS, t, build, state=True)

    def relay_chains(self, t: float, chains: dict[int, list[tuple]]) -> None:
        """The pass-down lists on the air: per receiving robot, the relay poses handed down to it."""
        def build():
            marks = []
            for r, pts in sorted(chains.items()):
                if pts:
                    marks.append(m.marker(t, MAP_FRAME, "relay_points", r, m.SPHERE_LIST, pts, CHAIN_RGBA, 0.2))
                if len(pts) >= 2:
                    marks.append(m.marker(t, MAP_FRAME, "relay_chain", r, m.LINE_STRIP, pts, CHAIN_RGBA, 0.05))
            return m.marker_array(t, MAP_FRAME, marks)
        self._log("/relay_chains", MARKERS, t, build, state=True)

    def iteration(self, t: float, entry: dict) -> None:
        """One entry of the iteration log, as JSON."""
        self._log("/iterations", STRING, t, lambda: m.string(json.dumps(entry, sort_keys=True)), state=True)

    def close(self) -> None:
        for s in self.sinks:
            s.close()
