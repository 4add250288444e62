"""In-process harness for debugging: the same World, Station and Robot objects stepped without Zenoh.

Not the product (the product is separate processes over Zenoh); this runs the identical pure logic in one
process so that a failing scenario can be inspected and stepped.
"""
from __future__ import annotations


from agents.robot import Robot
from central.station import Station
from protocol.codec import decode, encode
from protocol.messages import Frame, RobotConfig
from protocol.node import TickInput
from world.sim import World


class InProcess:
    def __init__(self, scenario, seed=1):
        self.world = World(scenario, seed)
        sc = scenario
        from world.__main__ import mission_config, robot_config
        self.mission = mission_config(sc, self.world)
        self.station = Station(self.mission)
        self.robots = {i: Robot(robot_config(sc, self.world, i)) for i in self.world.robots}
        self.rx = {}
        self.published = []

    def step(self):
        w = self.world
        k, t = w.tick, w.t
        tx, cmds = {}, {}
        live = {0, *self.robots}
        inp = TickInput(k, t, [decode(f, Frame) for f in self.rx.get(0, [])])
        out = self.station.step(inp)
        self.published += out.publish
        tx[0] = w.parse_tx(0, [encode(f) for f in out.frames])
        for rid, robot in self.robots.items():
            odom, scan = w.sense(rid)
            inp = TickInput(k, t, [decode(f, Frame) for f in self.rx.get(rid, [])], odom, scan)
            out = robot.step(inp)
            cmds[rid] = out.cmd or (0.0, 0.0)
            tx[rid] = w.parse_tx(rid, [encode(f) for f in out.frames])
        self.rx = w.deliver(tx, live)
        w.step(cmds)

    def run(self, until_s=None):
        limit = until_s or self.mission.max_sim_time_s
        while self.world.t < limit and self.station.ended is None:
            self.step()
        return self


def run_evaluated(scenario, seed=1, until_s=None):
    """Run ``scenario`` in process with the world's evaluator attached; returns (harness, result dict).

    The recorder gets what the Zenoh world would give it: true poses before each tick, the robots'
    estimates and central's placements as they are published, central's last merged map at the end.
    """
    import time

    from protocol import keys
    from protocol.messages import EvalEstimate, EvalPlacement
    from world import evaluate
    from world.recorder import Recorder

    h = InProcess(scenario, seed)
    rec = Recorder(scenario, h.world, seed)
    estimate_keys = {keys.eval_estimate(i) for i in h.robots}
    t0 = time.time()
    limit = until_s or scenario.limits.max_sim_time_s
    seen = 0
    for i, robot in h.robots.items():
        def hooked(inp, _step=robot.step):
            out = _step(inp)
            for k, d in out.publish:
                if k in estimate_keys:
                    rec.on_estimate(decode(d, EvalEstimate))
            return out
        robot.step = hooked
    while h.world.t < limit and h.station.ended is None:
        rec.on_sense(h.world.tick)
        h.step()
        for k, d in h.published[seen:]:
            if k == keys.EVAL_PLACEMENT:
                rec.on_placement(decode(d, EvalPlacement))
        seen = len(h.published)
    h.station._merged()
    g, m = h.station.merged
    rec.last_map = (g, m)
    rec.coverage = evaluate.completion_pct(g, m, rec.complete, scenario.meta)
    rec.iterations = h.station.iteration
    h.recorder = rec
    return h, rec.result(time.time() - t0)


if __name__ == "__main__":
    # python tests/harness.py house 3 4 [seed] [known|features]: in-process run, prints the evaluation.
    import dataclasses
    import json
    import sys

    from world.scenario import load_scenario

    name, n, rng = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    seed = int(sys.argv[4]) if len(sys.argv) > 4 else 1
    sc = load_scenario(name, robots=n, range_m=rng, seed=seed)
    if len(sys.argv) > 5:
        sc = dataclasses.replace(sc, merge=sys.argv[5])
    h, res = run_evaluated(sc, seed)
    print("end", h.station.ended, "iterations", res["iterations"], "completion", res["completion_pct"],
          "sim", round(h.world.t, 1), "wall", res["wall_time_s"])
    for key in ("ate", "ate_odometry", "map_quality", "merge"):
        print(key, json.dumps(res[key]))
