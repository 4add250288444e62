"""ROS 2 messages as plain dicts (the field layout of recording/ros2_defs.py), built from plain data:
poses are (x, y, theta) in metres and radians, times are sim seconds."""
from __future__ import annotations

import math

import numpy as np

# visualization_msgs/Marker types and actions
LINE_STRIP, LINE_LIST, SPHERE_LIST, TEXT_VIEW_FACING = 4, 5, 7, 9
ADD, DELETEALL = 0, 3


def stamp(t: float) -> dict:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def header(t: float, frame: str) -> dict:
    return {"stamp": stamp(t), "frame_id": frame}


def quaternion(theta: float) -> dict:
    """A rotation by ``theta`` about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2.0), "w": math.cos(theta / 2.0)}


def pose(p) -> dict:
    return {"position": {"x": float(p[0]), "y": float(p[1]), "z": 0.0}, "orientation": quaternion(float(p[2]))}


def pose_stamped(t: float, frame: str, p) -> dict:
    return {"header": header(t, frame), "pose": pose(p)}


def tf_message(t: float, parent: str, children: dict[str, tuple]) -> dict:
    """tf2_msgs/TFMessage: ``parent`` -> each child frame at its pose."""
    return {"transforms": [{"header": header(t, parent), "child_frame_id": child,
                            "transform": {"translation": {"x": float(p[0]), "y": float(p[1]), "z": 0.0},
                                          "rotation": quaternion(float(p[2]))}}
                           for child, p in children.items()]}


def occupancy_grid(t: float, frame: str, grid: np.ndarray, resolution: float, origin) -> dict:
    """nav_msgs/OccupancyGrid: ``grid[row, col]`` int8 (row = y, cell (0, 0) at ``origin``, a pose); the
    cells stay a numpy array here, the encoder writes them in one piece (recording/encoding.py)."""
    return {"header": header(t, frame),
            "info": {"map_load_time": stamp(t), "resolution": float(resolution), "width": int(grid.shape[1]),
                     "height": int(grid.shape[0]), "origin": pose(origin)},
            "data": np.ascontiguousarray(grid, dtype=np.int8)}


def laser_scan(t: float, frame: str, ranges: np.ndarray, range_min: float, range_max: float, scan_time: float) -> dict:
    """sensor_msgs/LaserScan of beams evenly around the full circle from angle 0 (inf: no return)."""
    n = len(ranges)
    inc = 2.0 * math.pi / n
    return {"header": header(t, frame), "angle_min": 0.0, "angle_max": (n - 1) * inc, "angle_increment": inc,
            "time_increment": 0.0, "scan_time": float(scan_time), "range_min": float(range_min),
            "range_max": float(range_max), "ranges": np.asarray(ranges, np.float32).tolist(), "intensities": []}


def string(text: str) -> dict:
    return {"data": text}


def color(rgba) -> dict:
    return {"r": float(rgba[0]), "g": float(rgba[1]), "b": float(rgba[2]), "a": float(rgba[3])}


def marker(t: float, frame: str, ns: str, mid: int, mtype: int, points, rgba, width: float, text: str = "") -> dict:
    """A visualization_msgs/Marker made of ``points`` ((x, y) pairs) at the frame's origin."""
    return {"header": header(t, frame), "ns": ns, "id": int(mid), "type": mtype, "action": ADD,
            "pose": pose((0.0, 0.0, 0.0)), "scale": {"x": width, "y": width, "z": width}, "color": color(rgba),
            "lifetime": {"sec": 0, "nanosec": 0}, "frame_locked": False,
            "points": [{"x": float(x), "y": float(y), "z": 0.0} for x, y in points], "colors": [],
            "text": text}


def marker_array(t: float, frame: str, markers: list[dict]) -> dict:
    """visualization_msgs/MarkerArray that replaces everything the topic showed before: DELETEALL first."""
    clear = {"header": header(t, frame), "action": DELETEALL}
    return {"markers": [clear, *markers]}
