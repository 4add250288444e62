"""What a recording (relaymap run --record) holds, read back with the mcap reader: size, topics with their
types and message counts, the sim time it spans and its size per sim minute; with --json, as JSON.

    python bench/recording_info.py runs/h34/run.mcap
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from recording.summary import summarize  # noqa: E402


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mcap", type=Path, help="a run.mcap")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = p.parse_args(argv)
    if not args.mcap.is_file():
        p.error(f"argument mcap: no such file: {args.mcap}")
    info = summarize(args.mcap)
    per_min = info["bytes"] / (info["span_s"] / 60.0) if info["span_s"] > 0 else None
    if args.json:
        print(json.dumps({**info, "bytes_per_sim_minute": per_min}, indent=2))
        return 0
    print(f"{args.mcap}: {info['bytes']} bytes ({info['bytes'] / 1e6:.2f} MB), profile {info['profile']}, "
          f"{info['messages']} messages over {info['span_s']:.1f} sim s"
          + (f", {per_min / 1e6:.2f} MB per sim minute" if per_min else ""))
    width = max(len(t) for t in info["topics"]) if info["topics"] else 0
    for topic, v in info["topics"].items():
        print(f"  {topic:<{width}}  {v['type']:<32} {v['messages']:>7}")
    for key, value in info["metadata"].items():
        print(f"  metadata {key}: {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
