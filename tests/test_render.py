"""relaymap render OUT: an MP4 of a recorded corridor run, one frame per sim second, read back by OpenCV."""
import subprocess
import sys
from pathlib import Path

import numpy as np

from test_integration import corridor_scenario
from test_recording import record_in_process

ROOT = Path(__file__).resolve().parents[1]


def test_render_makes_a_video_with_a_frame_per_sim_second(tmp_path):
    import cv2

    out = tmp_path / "out"
    res = record_in_process(corridor_scenario(tmp_path), out, 45.0)  # the world's feed, in one process
    proc = subprocess.run([sys.executable, "-m", "relaymap.cli", "render", str(out)], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    video = cv2.VideoCapture(str(out / "run.mp4"))
    assert video.isOpened()
    frames = []
    while True:
        ok, frame = video.read()
        if not ok:
            break
        frames.append(frame)
    assert abs(len(frames) - res["sim_time_s"]) <= 1
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == len(frames)
    assert f"{len(frames)} frames" in proc.stdout
    first, last = frames[0].astype(int), frames[-1].astype(int)
    assert np.abs(last - first).mean() > 1.0  # the map has grown and the robots have moved

    def free_px(img):  # the map's free cells are drawn white
        return int((img.min(axis=2) > 240).sum())

    assert free_px(frames[-1]) > free_px(frames[0])


def test_render_writes_where_it_is_told(tmp_path):
    import cv2

    out = tmp_path / "out"
    record_in_process(corridor_scenario(tmp_path), out, 5.0)
    target = tmp_path / "clip.mp4"
    proc = subprocess.run([sys.executable, "-m", "relaymap.cli", "render", str(out), "--out", str(target)], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert abs(int(cv2.VideoCapture(str(target)).get(cv2.CAP_PROP_FRAME_COUNT)) - 5) <= 1


def test_render_without_a_recording_or_of_junk_stops_with_a_message(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "relaymap.cli", "render", str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "run.mcap" in proc.stderr and "--record" in proc.stderr
    (tmp_path / "run.mcap").write_bytes(b"not an mcap file at all" * 10)
    proc = subprocess.run([sys.executable, "-m", "relaymap.cli", "render", str(tmp_path)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "relaymap render: error:" in proc.stderr, proc.stderr[-2000:]
