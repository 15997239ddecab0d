"""``python -m vib_twin.bench.peak_rss CMD ...``: run a command, then print its own peak RSS.

Linux carries a process's ``ru_maxrss`` over fork and exec: a child of the benchmark process
(hundreds of MB by the time the analysis figure runs) reports at least the benchmark's RSS.
A child of this small launcher starts from the launcher's few MB, so its ``wait4`` figure is
the command's own high-water mark.
"""

from __future__ import annotations

import os
import subprocess
import sys

PEAK_LINE = "peak_rss_kb:"


def main() -> None:
    proc = subprocess.Popen(sys.argv[1:])
    _, status, usage = os.wait4(proc.pid, 0)
    sys.stderr.write(f"{PEAK_LINE} {usage.ru_maxrss}\n")
    sys.exit(os.waitstatus_to_exitcode(status))


if __name__ == "__main__":
    main()
