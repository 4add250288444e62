"""Trace a recorded run's SLAM against the truth, scan by scan: where and how a robot's error enters.

Reads a recording of bench_slam_team.py (every robot's odometry and scans, and the true poses for the
evaluation) and replays one robot through a tracker (the default, or a variant), then prints, in the
world frame:

    python bench/slam_trace.py /tmp/office5.npz --robot 1 --from 340 --to 380
        one line per scan: true position, position error (cm), heading error, the gate's reason and
        eigenvalue ratio, the correction the match made to the prediction, the jump support, and
        whether the scan went into the map;
    python bench/slam_trace.py /tmp/office5.npz --corrections
        every correction of 1.5 cm or more that the jump support test judged, for every robot, as
        "right" (the error shrank by over 1 cm), "wrong" (it grew by over 1 cm) or "-", and a summary:
        how many of each were refused, and the support of those that passed (docs/slam.md, "Tools").

The tracker never sees the truth; it is only compared with it here.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "bench"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from agents.mapping import LogOddsGrid  # noqa: E402
from agents.slam import PoseTracker, SlamConfig  # noqa: E402
from bench_slam_team import _parse_variant, apply_fixes, recorded_fixes, variant_config  # noqa: E402


def _rot(theta: float, v):
    c, s = math.cos(theta), math.sin(theta)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1])


def replay_robot(d, robot: int, variant: dict):
    """Yield one dict per scan of ``robot`` in recording ``d``: the tracker's result next to the truth,
    vectors in the world frame (the robot's frame turned by its true start heading)."""
    grid = LogOddsGrid()
    radius = float(d["radius"])
    tracker = PoseTracker(grid, variant_config(SlamConfig(range_max=float(d["range_max"])), variant))
    start = d[f"r{robot}_start"]
    fixes = recorded_fixes(d, robot)
    for k, (o, r, truth, t) in enumerate(zip(d[f"r{robot}_odom"], d[f"r{robot}_ranges"], d[f"r{robot}_truth"],
                                             d[f"r{robot}_t"])):
        tracker.last_result = None
        inserts = tracker.inserts
        tracker.update(tuple(o), r)
        apply_fixes(tracker, fixes.get(k, ()))  # the run's teammate fixes, as in the run
        est = tracker.pose
        grid.clear_disc(est[0], est[1], radius)
        res = tracker.last_result
        row = {"k": k, "t": float(t), "at": tuple(np.add(start[:2], _rot(start[2], truth[:2]))),
               "err": _rot(start[2], (est[0] - truth[0], est[1] - truth[1])),
               "err_deg": math.degrees(math.remainder(est[2] - truth[2], 2 * math.pi)),
               "inserted": tracker.inserts > inserts, "reason": None}
        if res is not None:
            row.update(reason=res.reason, eig_ratio=res.eig_ratio, support=res.support, refused=res.jump_refused,
                       correction=_rot(start[2], (est[0] - res.prior[0], est[1] - res.prior[1])))
            if res.proposed is not None and math.isfinite(res.support):
                e0 = math.hypot(res.prior[0] - truth[0], res.prior[1] - truth[1])
                e1 = math.hypot(res.proposed[0] - truth[0], res.proposed[1] - truth[1])
                row["proposal"] = {"size_m": math.hypot(res.proposed[0] - res.prior[0], res.proposed[1] - res.prior[1]),
                                   "error_before_m": e0, "error_after_m": e1,
                                   "class": "wrong" if e1 > e0 + 0.01 else ("right" if e1 < e0 - 0.01 else "-")}
        yield row


def format_row(row: dict) -> str:
    ex, ey = row["err"]
    line = (f"t {row['t']:7.1f} at ({row['at'][0]:6.2f},{row['at'][1]:6.2f}) err ({ex * 100:+5.1f},{ey * 100:+5.1f}) cm"
            f" {row['err_deg']:+5.2f} deg")
    if row["reason"] is not None:
        cx, cy = row["correction"]
        line += (f"  {row['reason']:<10} ratio {row['eig_ratio']:.3f} corr ({cx * 100:+5.1f},{cy * 100:+5.1f}) cm"
                 f" support {row['support']:6.1f}{' REFUSED' if row['refused'] else ''}")
    return line + ("  inserted" if row["inserted"] else "")


def corrections(d, variant: dict) -> list[dict]:
    """Every judged correction of every robot, with its robot, time, support, refusal and class."""
    out = []
    for robot in d["ids"]:
        for row in replay_robot(d, int(robot), variant):
            if "proposal" in row:
                out.append({"robot": int(robot), "t": row["t"], "support": row["support"],
                            "refused": row["refused"], **row["proposal"]})
    return out


def summary(rows: list[dict]) -> list[str]:
    lines = []
    for cls in ("right", "wrong"):
        sel = [r for r in rows if r["class"] == cls]
        passed = [r["support"] for r in sel if not r["refused"]]
        line = f"{cls}: {len(sel)} proposed, {len(sel) - len(passed)} refused"
        if passed:
            q = np.percentile(passed, [10, 50, 90])
            line += f"; support of the {len(passed)} passed: 10/50/90 % {q[0]:.0f} / {q[1]:.0f} / {q[2]:.0f}"
        lines.append(line)
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", type=Path)
    ap.add_argument("--robot", type=int, default=None, help="the robot to trace (default: the first)")
    ap.add_argument("--from", type=float, default=0.0, dest="t0", help="first sim second to print")
    ap.add_argument("--to", type=float, default=math.inf, dest="t1", help="last sim second to print")
    ap.add_argument("--variant", default="", help="SlamConfig variant, as in bench_slam_team.py (key=value,...)")
    ap.add_argument("--corrections", action="store_true", help="classify every judged correction instead")
    a = ap.parse_args(argv)
    if not a.recording.is_file():
        ap.error(f"recording: no such file {a.recording}")
    d = np.load(a.recording)
    variant = _parse_variant(a.variant)
    if a.corrections:
        rows = corrections(d, variant)
        for r in rows:
            print(f"robot {r['robot']} t {r['t']:7.1f} size {r['size_m'] * 100:4.1f} cm error {r['error_before_m'] * 100:4.1f}"
                  f" -> {r['error_after_m'] * 100:4.1f} cm {r['class']:<5} support {r['support']:6.1f}"
                  f"{' refused' if r['refused'] else ''}")
        print("\n".join(summary(rows)))
        return 0
    ids = [int(i) for i in d["ids"]]
    robot = ids[0] if a.robot is None else a.robot
    if robot not in ids:
        ap.error(f"--robot: {robot} is not in the recording (robots {ids})")
    for row in replay_robot(d, robot, variant):
        if row["t"] > a.t1:
            break
        if row["t"] >= a.t0:
            print(format_row(row))
    return 0


if __name__ == "__main__":
    sys.exit(main())
