"""Fuzz a real run with every role's own credentials, and compare it with the same run left alone.

    python bench/fuzz_run.py [--scenario house --robots 3 --range 4 --seed 1] [--per-key 10000] [--out DIR]
                             [--bombs-only]

Runs the scenario twice through ``relaymap run``: once clean, once while one fuzzer per role (central and
each robot, each with that process's credentials from the run folder) publishes ``--per-key`` messages on
every key its role may put on: random bytes, valid messages cut short, messages over the size limit,
valid messages of the wrong type, and map bombs (a megabyte that inflates to a gibibyte). Every one of
them lands on a key the world reads. Prints, per key, what was sent against what the world counted as
rejected, whether the run's figures equal the clean run's, and the world's peak RSS in both runs.
Exits 1 if anything was not counted, a figure moved, or a process failed.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import socket
import subprocess
import sys
import threading
import time
import zlib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import zenoh  # noqa: E402

from protocol import keys  # noqa: E402
from protocol.access import read_credentials, user_for  # noqa: E402
from protocol.codec import MAX_MESSAGE_BYTES, encode  # noqa: E402
from protocol.messages import Cmd, EvalMap, Tick, TxBatch  # noqa: E402
from protocol.session import client_config  # noqa: E402
from relaymap.launcher import free_port  # noqa: E402

BLOCK_WAIT_S = 600.0
SAME = ("iterations", "completion_pct", "completion_per_iteration", "map_quality", "radio", "ate", "end_reason")


def role_keys(node: int) -> list[str]:
    """Every key a node's role may put on (protocol/access.py), all of which the world reads."""
    if node == 0:
        return [keys.radio_tx(0), keys.CONTROL_END, keys.EVAL_MAP, keys.EVAL_ITERATION, keys.EVAL_PLACEMENT,
                keys.eval_stats(0), keys.eval_team(0)]
    return [keys.radio_tx(node), keys.cmd(node), keys.eval_estimate(node), keys.eval_stats(node), keys.eval_team(node)]


def junk(rng: random.Random, key: str, i: int) -> bytes:
    """Message ``i`` for ``key``: cycles through the kinds; none is a valid message for that key."""
    kind = i % 5
    if kind == 0:
        return rng.randbytes(rng.randrange(0, 600))
    if kind == 1:
        valid = encode(TxBatch(i, [b"x" * 40])) if "radio/tx" in key else encode(Cmd(i, 0.1, 0.0))
        return valid[:rng.randrange(0, len(valid))]  # cut short
    if kind == 2:
        wrong = Cmd(i, 0.1, 0.0) if "radio/tx" in key else Tick(i, 0.1)
        return encode(wrong if "sim/cmd" not in key else TxBatch(i, []))  # a valid message of another type
    if kind == 3 and i % 500 == 3:
        return bytes(MAX_MESSAGE_BYTES + 1)  # over the size limit (a few: they are big)
    if kind == 4 and key == keys.EVAL_MAP and i % 100 == 4:
        return BOMB_DECLARED_HUGE if i % 200 == 4 else BOMB_DECLARED_SMALL
    return rng.randbytes(rng.randrange(600, 4000))


# a gibibyte of zeros in about a megabyte: declared as what it is, and declared as a 100 x 100 map
_GIB = zlib.compress(bytes(1 << 30), 9)
BOMB_DECLARED_HUGE = encode(EvalMap(1, 1.0, 32768, 32768, 0.05, (0.0, 0.0), _GIB, False))
BOMB_DECLARED_SMALL = encode(EvalMap(1, 1.0, 100, 100, 0.05, (0.0, 0.0), _GIB, False))


def fuzz(node: int, out: Path, port: int, per_key: int, sent: dict, stop: threading.Event,
         bombs_only: bool = False) -> None:
    cred = out / "credentials" / f"{user_for(node)}.cred"
    while not cred.exists() and not stop.wait(0.1):
        pass
    while not stop.is_set():  # the router may not be up yet: wait for its port before Zenoh tries it
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
            break
        except OSError:
            stop.wait(0.2)
    while True:
        conf = client_config(f"tcp/127.0.0.1:{port}", credentials=read_credentials(cred))
        # Zenoh closes a link whose blocking puts cannot be queued for a while (the world, the receiver,
        # is busy with the run): the fuzzer waits instead, so that every message it counts as sent arrives
        conf.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                          json.dumps(int(BLOCK_WAIT_S * 1e6)))
        try:
            s = zenoh.open(conf)
            break
        except zenoh.ZError:
            if stop.wait(0.2):
                return
    ticks: list[int] = []
    over = threading.Event()
    clock = s.declare_subscriber(keys.CLOCK, lambda sample: ticks.append(1))
    done = s.declare_subscriber(keys.CONTROL_SHUTDOWN, lambda sample: over.set())  # both a node's inputs
    try:
        while len(ticks) < 50 and not stop.wait(0.05):  # the lockstep runs: the world reads by now
            pass
        # the clock is not heard any more: a fuzzer busy putting would read it slowly, the world's
        # blocking clock puts to it would stall, and the world would close the link with what it queued
        clock.undeclare()
        rng = random.Random(node)
        targets = ([keys.EVAL_MAP] if node == 0 else []) if bombs_only else role_keys(node)
        pubs = {key: s.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK) for key in targets}
        # a publisher sends only once the router has told it of the world's subscriber
        while not all(p.matching_status.matching for p in pubs.values()) and not stop.wait(0.02):
            pass
        for i in range(per_key):  # every key in turn, so that all get as far if the run ends first
            if over.is_set() or stop.is_set():
                break
            for key, pub in pubs.items():
                pub.put((BOMB_DECLARED_HUGE if i % 2 else BOMB_DECLARED_SMALL) if bombs_only else junk(rng, key, i))
                sent[key] = sent.get(key, 0) + 1
        # the session stays open until the run ends: closing it could drop what is still queued on the link
        while not over.is_set() and not stop.wait(0.1):
            pass
        for pub in pubs.values():
            pub.undeclare()
    finally:
        done.undeclare()
        s.close()


def peak_rss_mib(pattern: str, stop: threading.Event, peak: dict) -> None:
    """The highest VmHWM of the processes whose command line contains ``pattern``, while the run lasts."""
    while not stop.wait(0.5):
        pids = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout.split()
        for pid in pids:
            try:
                for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                    if line.startswith("VmHWM:"):
                        peak["mib"] = max(peak.get("mib", 0.0), int(line.split()[1]) / 1024)
            except OSError:
                pass


def run(args, out: Path, fuzzed: bool) -> tuple[int, dict, dict, float]:
    port = free_port()
    stop, sent, peak = threading.Event(), {}, {}
    threads = [threading.Thread(target=peak_rss_mib, args=(f"world .*--listen tcp/127.0.0.1:{port}", stop, peak),
                                daemon=True)]
    if fuzzed:
        threads += [threading.Thread(target=fuzz, args=(n, out, port, args.per_key, sent, stop, args.bombs_only),
                                     daemon=True) for n in range(0, args.robots + 1)]
    for t in threads:
        t.start()
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "run", "--scenario", args.scenario, "--robots",
                        str(args.robots), "--range", str(args.range), "--seed", str(args.seed), "--out", str(out),
                        "--port", str(port)], cwd=ROOT, capture_output=True, text=True)
    stop.set()
    for t in threads:
        t.join(120)
    result = json.loads((out / "result.json").read_text()) if (out / "result.json").exists() else {}
    return p.returncode, result, sent, peak.get("mib", float("nan"))


def main() -> int:
    zenoh.init_log_from_env_or("warn")  # a link Zenoh closes under the fuzzers is worth seeing
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="house")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--range", type=float, default=4.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--per-key", type=int, default=10_000)
    ap.add_argument("--out", type=Path, default=Path("runs/fuzz"))
    ap.add_argument("--bombs-only", action="store_true",
                    help="only map bombs, --per-key of them on eval/map, to see what they alone cost in memory")
    args = ap.parse_args()
    t0 = time.monotonic()
    rc_clean, clean, _, rss_clean = run(args, args.out / "clean", fuzzed=False)
    rc, fuzzed, sent, rss = run(args, args.out / "fuzzed", fuzzed=True)
    counted = fuzzed.get("rejected_at_world", {})
    ok = rc_clean == 0 and rc == 0
    print(f"fuzz: {args.scenario}, {args.robots} robots, range {args.range:g} m, seed {args.seed}; "
          f"{args.per_key} messages per key ({time.monotonic() - t0:.0f} s wall)")
    print(f"  exit codes: clean {rc_clean}, fuzzed {rc}")
    print(f"  {'key':34s} {'sent':>8s} {'counted':>8s}")
    short = [k for k in sent if sent[k] < args.per_key]
    if short:
        ok = False
        print(f"  the run ended before {len(short)} keys had their {args.per_key} messages: use a longer run")
    for key in sorted(sent):
        mark = "" if counted.get(key, 0) == sent[key] else "   <- NOT ALL COUNTED"
        ok &= not mark
        print(f"  {key:34s} {sent[key]:8d} {counted.get(key, 0):8d}{mark}")
    print(f"  total: sent {sum(sent.values())}, counted {sum(counted.get(k, 0) for k in sent)}; "
          f"rejected by the nodes themselves: {dict((k, v) for k, v in fuzzed.get('rejected_frames', {}).items() if k != 'world')}")
    for key in SAME:
        same = clean.get(key) == fuzzed.get(key)
        ok &= same
        print(f"  {key}: {'same as the clean run' if same else 'DIFFERS'} ({json.dumps(fuzzed.get(key))[:80]})")
    print(f"  world peak RSS: clean {rss_clean:.0f} MiB, fuzzed {rss:.0f} MiB (ratio {rss / rss_clean:.2f})")
    print("fuzz: OK" if ok else "fuzz: FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
