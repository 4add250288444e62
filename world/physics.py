"""Rigid-body simulation of differential-drive robots among static walls (pymunk 7)."""
from __future__ import annotations

import math

import numpy as np
import pymunk

from mapcore.poses import wrap_angle

WALL_TYPE = 1
ROBOT_TYPE = 2


class Physics:
    """Walls as static boxes, robots as dynamic discs driven by (v, w) commands."""

    def __init__(self, rects, robot_radius: float = 0.2, max_v: float = 0.26, max_w: float = 1.82,
                 substeps: int = 5, mass: float = 1.8):
        self.robot_radius = float(robot_radius)
        self.max_v = float(max_v)
        self.max_w = float(max_w)
        self.substeps = int(substeps)
        self.mass = float(mass)
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        # pymunk's default slop (0.1) is in world units, i.e. 10 cm here: far too loose for robots in metres.
        self.space.collision_slop = 0.001
        self.space.iterations = 20
        for xmin, ymin, xmax, ymax in np.asarray(rects, dtype=float).reshape(-1, 4):
            box = pymunk.Poly.create_box_bb(self.space.static_body, pymunk.BB(xmin, ymin, xmax, ymax))
            box.friction = 0.0
            box.collision_type = WALL_TYPE
            self.space.add(box)
        self._bodies: dict[int, pymunk.Body] = {}
        self._shapes: dict[int, pymunk.Circle] = {}
        self._cmd: dict[int, tuple[float, float]] = {}
        self._contacts: dict[int, int] = {}
        self.space.on_collision(ROBOT_TYPE, None, begin=self._on_begin)

    def _on_begin(self, arbiter, space, data):
        for shape in arbiter.shapes:
            rid = getattr(shape, "rid", None)
            if rid is not None and rid in self._contacts:
                self._contacts[rid] += 1

    def add_robot(self, rid: int, pose) -> None:
        """Place robot ``rid`` at pose (x, y, theta); raises ValueError if it would overlap anything."""
        if rid in self._bodies:
            raise ValueError(f"robot {rid} already exists")
        x, y, theta = (float(p) for p in pose)
        # Infinite moment: contacts never spin the robot, its rotation comes only from the command.
        body = pymunk.Body(self.mass, math.inf)
        body.position = (x, y)
        body.angle = theta
        body.velocity_func = self._make_velocity_func(rid)
        shape = pymunk.Circle(body, self.robot_radius)
        shape.friction = 0.0
        shape.collision_type = ROBOT_TYPE
        shape.rid = rid
        hit = self.space.point_query_nearest((x, y), self.robot_radius, pymunk.ShapeFilter())
        if hit is not None and hit.distance < self.robot_radius - 1e-9:
            raise ValueError(f"robot {rid} at ({x:.3f}, {y:.3f}) overlaps a wall or a robot")
        self.space.add(body, shape)
        self._bodies[rid] = body
        self._shapes[rid] = shape
        self._cmd[rid] = (0.0, 0.0)
        self._contacts[rid] = 0

    def remove_robot(self, rid: int) -> None:
        """Take robot ``rid`` out of the world (e.g. a dead node)."""
        self.space.remove(self._bodies.pop(rid), self._shapes.pop(rid))
        del self._cmd[rid]
        del self._contacts[rid]

    def set_cmd(self, rid: int, v: float, w: float) -> tuple[float, float]:
        """Set the (v, w) command of ``rid``, clamped to the limits; returns the clamped pair."""
        if rid not in self._bodies:
            raise KeyError(rid)
        v = min(max(float(v), -self.max_v), self.max_v)
        w = min(max(float(w), -self.max_w), self.max_w)
        if not (math.isfinite(v) and math.isfinite(w)):
            v, w = 0.0, 0.0
        self._cmd[rid] = (v, w)
        return v, w

    def step(self, dt: float) -> None:
        """Advance ``dt`` seconds under the current commands."""
        h = float(dt) / self.substeps
        for rid in sorted(self._bodies):
            # pymunk moves bodies with last substep's solved velocity before solving contacts, so the
            # first substep of a new command uses the command minus its push into current contacts.
            body = self._bodies[rid]
            body.velocity = self._contact_free(body, self._drive_velocity(rid, body))
            body.angular_velocity = self._cmd[rid][1]
        for _ in range(self.substeps):
            self.space.step(h)
        for body in self._bodies.values():
            # Keep the stored angle bounded so long runs do not lose precision.
            body.angle = wrap_angle(body.angle)

    def _drive_velocity(self, rid: int, body: pymunk.Body) -> tuple[float, float]:
        v = self._cmd[rid][0]
        return v * math.cos(body.angle), v * math.sin(body.angle)

    @staticmethod
    def _contact_free(body: pymunk.Body, vel: tuple[float, float]) -> tuple[float, float]:
        vx, vy = vel
        for arb in _arbiters(body):
            n = arb.normal
            # The normal points from the first shape to the second; make it point away from this body.
            if arb.shapes[0].body is not body:
                n = -n
            push = vx * n.x + vy * n.y
            if push > 0.0:
                vx, vy = vx - push * n.x, vy - push * n.y
        return vx, vy

    def _make_velocity_func(self, rid: int):
        def velocity_func(body, gravity, damping, dt):
            # Runs before the contact solver each substep: impose the command, let contacts cut it.
            body.velocity = self._drive_velocity(rid, body)
            body.angular_velocity = self._cmd[rid][1]
        return velocity_func

    def pose(self, rid: int) -> tuple[float, float, float]:
        """True pose (x, y, theta) of ``rid``, theta in (-pi, pi]."""
        body = self._bodies[rid]
        return float(body.position.x), float(body.position.y), wrap_angle(body.angle)

    def robot_ids(self) -> list[int]:
        return sorted(self._bodies)

    def contacts(self, rid: int) -> int:
        """Number of collisions (wall or robot) ``rid`` has started so far."""
        return self._contacts[rid]


def _arbiters(body: pymunk.Body) -> list:
    out = []
    body.each_arbiter(out.append)
    return out
