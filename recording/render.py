"""A video of a recorded run (OUT/run.mcap): one frame per sim second showing the map as it grows (central's
merged map, each robot's own map over it), the robots' true paths, the radio links, the frontiers, the
relay chains and the robots. Read with the mcap reader and mcap-ros2-support's decoder, drawn with
OpenCV, written as MP4 (mp4v) at FPS frames per second (so FPS times faster than the run).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from recording.mcap_sink import METADATA_NAME

FPS = 10
MAX_SIDE_PX = 960
MARGIN_M = 0.5
# BGR
UNKNOWN, FREE, OCCUPIED = (150, 150, 150), (255, 255, 255), (40, 40, 40)
LINK, FRONTIER, CHAIN, GOAL = (255, 160, 30), (0, 140, 255), (200, 50, 150), (130, 20, 230)
ROBOT_COLOURS = [(200, 80, 0), (0, 160, 0), (0, 0, 220), (160, 0, 160), (0, 160, 160), (120, 120, 0)]


class RenderError(Exception):
    """A recording that cannot be rendered; the message says why."""


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


class Canvas:
    """World (map frame) to pixels: x right, y up, ``ppm`` pixels per metre over ``bounds``."""

    def __init__(self, bounds):
        x0, y0, x1, y1 = bounds
        self.x0, self.y1 = x0 - MARGIN_M, y1 + MARGIN_M
        w_m, h_m = x1 - x0 + 2 * MARGIN_M, y1 - y0 + 2 * MARGIN_M
        self.ppm = MAX_SIDE_PX / max(w_m, h_m)
        # even sides: what most MP4 decoders expect
        self.w, self.h = 2 * int(math.ceil(w_m * self.ppm / 2)), 2 * int(math.ceil(h_m * self.ppm / 2))

    def px(self, x: float, y: float) -> tuple[int, int]:
        return int(round((x - self.x0) * self.ppm)), int(round((self.y1 - y) * self.ppm))

    def grid_layer(self, cells: np.ndarray, resolution: float, origin) -> np.ndarray:
        """The grid drawn onto the canvas as 0 unknown / 1 free / 2 occupied (nearest cell)."""
        import cv2

        ox, oy, th = origin
        c, s = math.cos(th), math.sin(th)
        # grid (col, row) -> map frame: origin + R(th) * res * (col, row); then -> pixels
        a = np.array([[c * resolution, -s * resolution, ox], [s * resolution, c * resolution, oy], [0, 0, 1]])
        p = np.array([[self.ppm, 0, -self.x0 * self.ppm], [0, -self.ppm, self.y1 * self.ppm], [0, 0, 1]])
        m = (p @ a)[:2]
        codes = np.zeros(cells.shape, np.uint8)
        codes[cells == 0] = 1
        codes[cells > 50] = 2
        codes[(cells > 0) & (cells <= 50)] = 1
        return cv2.warpAffine(codes, m, (self.w, self.h), flags=cv2.INTER_NEAREST, borderValue=0)


class Scene:
    """What the run looks like at the current sim time, from the messages read so far."""

    def __init__(self):
        self.layers: dict[str, np.ndarray] = {}  # map topic -> its drawn layer
        self.paths: dict[int, list[tuple[float, float]]] = {}
        self.poses: dict[int, tuple] = {}
        self.links: list = []
        self.frontiers: list = []
        self.chains: list = []
        self.goals: list = []
        self.iteration = 0
        self.source: tuple | None = None  # the radio source, where central stands


def _robot(topic: str) -> int | None:
    head = topic.split("/")[1]
    return int(head[5:]) if head.startswith("robot") and head[5:].isdigit() else None


def _markers(msg, kinds) -> list:
    """Points of the markers of ``kinds`` (Marker types) in a MarkerArray, one list per marker."""
    return [[(p.x, p.y) for p in mk.points] for mk in msg.markers if mk.action == 0 and mk.type in kinds]


def _apply(scene: Scene, canvas: Canvas, topic: str, schema: str, data: bytes, decoder) -> None:
    from recording.encoding import decode_occupancy_grid

    if schema == "nav_msgs/OccupancyGrid":
        head, cells = decode_occupancy_grid(data)
        o = head.info.origin
        scene.layers[topic] = canvas.grid_layer(cells, head.info.resolution,
                                                (o.position.x, o.position.y, _yaw(o.orientation)))
        return
    msg = decoder(data)
    r = _robot(topic)
    if r is not None and topic.endswith("/pose/true"):
        p = msg.pose
        scene.poses[r] = (p.position.x, p.position.y, _yaw(p.orientation))
        scene.paths.setdefault(r, []).append((p.position.x, p.position.y))
    elif topic == "/radio/links":
        pts = [p for line in _markers(msg, (5,)) for p in line]
        scene.links = list(zip(pts[0::2], pts[1::2]))
    elif topic == "/frontiers":
        scene.frontiers = [p for pts in _markers(msg, (7,)) for p in pts]
    elif topic == "/relay_chains":
        scene.chains = _markers(msg, (4,))
    elif topic == "/goals":
        scene.goals = [p for pts in _markers(msg, (7,)) for p in pts]
    elif topic == "/iterations":
        scene.iteration = max(scene.iteration, int(json.loads(msg.data).get("iteration", 0)))


def _draw(scene: Scene, canvas: Canvas, t: float) -> np.ndarray:
    import cv2

    img = np.empty((canvas.h, canvas.w, 3), np.uint8)
    img[:] = UNKNOWN
    order = sorted(scene.layers, key=lambda k: (k != "/map", k))  # the merged map first, robots' maps over it
    for topic in order:
        layer = scene.layers[topic]
        img[layer == 1] = FREE
    for topic in order:
        img[scene.layers[topic] == 2] = OCCUPIED
    for a, b in scene.links:
        cv2.line(img, canvas.px(*a), canvas.px(*b), LINK, 2, cv2.LINE_AA)
    for pts in scene.chains:
        cv2.polylines(img, [np.array([canvas.px(*p) for p in pts], np.int32)], False, CHAIN, 2, cv2.LINE_AA)
    for p in scene.frontiers:
        cv2.circle(img, canvas.px(*p), 5, FRONTIER, -1, cv2.LINE_AA)
    for p in scene.goals:
        cv2.drawMarker(img, canvas.px(*p), GOAL, cv2.MARKER_TILTED_CROSS, 12, 2)
    radius = max(3, int(0.2 * canvas.ppm))
    for r in sorted(scene.poses):
        colour = ROBOT_COLOURS[(r - 1) % len(ROBOT_COLOURS)]
        path = scene.paths.get(r, [])
        if len(path) >= 2:
            cv2.polylines(img, [np.array([canvas.px(*p) for p in path], np.int32)], False, colour, 1, cv2.LINE_AA)
        x, y, th = scene.poses[r]
        c = canvas.px(x, y)
        cv2.circle(img, c, radius, colour, -1, cv2.LINE_AA)
        cv2.line(img, c, canvas.px(x + 0.35 * math.cos(th), y + 0.35 * math.sin(th)), (0, 0, 0), 2, cv2.LINE_AA)
        cv2.putText(img, str(r), (c[0] + radius, c[1] - radius), cv2.FONT_HERSHEY_SIMPLEX, 0.5, colour, 1, cv2.LINE_AA)
    if scene.source is not None:
        cv2.drawMarker(img, canvas.px(*scene.source), (0, 0, 0), cv2.MARKER_TRIANGLE_UP, 14, 2)
    cv2.putText(img, f"t = {t:5.0f} s   iteration {scene.iteration}", (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                (0, 0, 0), 1, cv2.LINE_AA)
    return img


def render(mcap_path: Path, out_path: Path, fps: int = FPS) -> int:
    """Writes the video of the recording at ``mcap_path`` to ``out_path``; returns its frame count: one
    per whole sim second from 0 to the last message's, each showing what had happened by then."""
    import cv2
    from mcap.exceptions import McapError
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    try:
        f = open(mcap_path, "rb")
    except OSError as e:
        raise RenderError(f"cannot read {mcap_path}: {e.strerror}") from None
    with f:
        try:
            reader = make_reader(f)
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}.get(METADATA_NAME)
            if meta is None or "bounds" not in meta:
                raise RenderError(f"{mcap_path} has no relaymap metadata (not a relaymap recording)")
            canvas = Canvas(json.loads(meta["bounds"]))
            writer = cv2.VideoWriter(str(out_path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (canvas.w, canvas.h))
            if not writer.isOpened():
                raise RenderError(f"cannot write the video {out_path}")
            scene, frame, decoders, t = Scene(), 0, {}, 0.0
            if "source" in meta:
                scene.source = tuple(json.loads(meta["source"]))
            try:
                for schema, channel, message in reader.iter_messages(log_time_order=True):
                    t = message.log_time / 1e9
                    while frame < t - 1e-9:  # frame f shows everything up to sim time f
                        writer.write(_draw(scene, canvas, frame))
                        frame += 1
                    if schema.id not in decoders:
                        decoders[schema.id] = factory.decoder_for(channel.message_encoding, schema)
                    _apply(scene, canvas, channel.topic, schema.name, message.data, decoders[schema.id])
                while frame <= t + 1e-9:  # the last whole second
                    writer.write(_draw(scene, canvas, frame))
                    frame += 1
            finally:
                writer.release()
        except McapError as e:
            raise RenderError(f"{mcap_path} is not a readable MCAP file: {e}") from None
    return frame
