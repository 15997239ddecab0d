"""The recorder node whose write cache cannot keep up: it warns (throttled), says at exit
what it dropped per topic, and writes the rest; kept + dropped = published, topic by topic."""

from __future__ import annotations

import re
import signal
import subprocess
import time
from pathlib import Path

import pytest
from conftest import StderrLines, exe, stop
from test_live_cab_seat import read_bag

pytestmark = pytest.mark.live

TOPICS = ["/seat/imu", "/cab/imu", "/cab/joint_states", "/cab/mounts", "/clock"]
SAMPLES = 3001  # 3 s at 1 kHz, sample 0 included


def test_a_recorder_whose_cache_overflows_says_what_it_dropped_and_keeps_the_rest(
    tmp_path: Path, ros_env: dict[str, str]
) -> None:
    out = tmp_path / "cached"
    # a cache of one message, fed as fast as the twin can publish: passes of several
    # messages arrive while the writer thread still holds the last one
    rec = subprocess.Popen(
        [exe("bag_recorder"), "-o", str(out), "--max-cache-messages", "1", "--compress",
         *TOPICS],
        env=ros_env, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    log = StderrLines(rec)
    try:
        # the recorder subscribes as the twin's publishers appear; the twin waits for it
        sim = subprocess.run(
            [exe("cab_seat_sim"), "--ros-args", "-p", "scenario:=flat_6kmh",
             "-p", "duration:=3.0", "-p", "real_time_factor:=0.0",
             "-p", "wait_for_subscribers:=1"],
            env=ros_env, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert sim.returncode == 0, sim.stderr
        time.sleep(1.0)  # the last messages off the wire
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
    finally:
        stop(rec)
    assert rec.returncode == 0
    text = log.text()
    assert "Traceback" not in text
    summary = [line for line in text.splitlines() if "WARNING: write cache full" in line]
    assert len(summary) == 1, text  # the summary at exit
    dropped = {t: int(n) for t, n in re.findall(r"(/[\w/]+): (\d+)", summary[0].split("so far")[1])}
    throttled = [line for line in text.splitlines() if "[WARN]" in line and "cache full" in line]
    assert throttled  # warned while it ran, throttled: far fewer lines than drops
    assert len(throttled) < sum(dropped.values())
    kept = {topic: len(messages) for topic, messages in read_bag(out).items()}
    for topic in TOPICS:
        # every message published is in the bag or counted as dropped, none twice
        assert kept.get(topic, 0) + dropped.get(topic, 0) == SAMPLES, (topic, kept, dropped)
    assert sum(dropped.values()) > 0
