"""Whole-process wall times of roadrec commands, binaries alternated on one core.

The JSON's `wall_time_s` is an integration's own clock; a user waits for the whole process (the
model read, the road checked and read, the records written). This times that, with each binary
run in turn so that the machine's drift falls on all of them alike, and prints the median and
the spread of each (issue 14's figures in README.md, "Issue 14 side by side").

    python3 benches/whole_process.py 5 before/roadrec target/release/roadrec -- \
        simulate --model macpherson --road c.csv --out x.csv --json

Needs `taskset` (util-linux); the standard library only.
"""

import statistics
import subprocess
import sys
import time


def main() -> None:
    if "--" not in sys.argv or len(sys.argv) < 4:
        sys.exit(__doc__)
    split = sys.argv.index("--")
    runs, binaries, args = int(sys.argv[1]), sys.argv[2:split], sys.argv[split + 1 :]
    times = {b: [] for b in binaries}
    for _ in range(runs):
        for b in binaries:
            start = time.perf_counter()
            done = subprocess.run(["taskset", "-c", "0", b, *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            times[b].append(time.perf_counter() - start)
            if done.returncode != 0:
                sys.exit(f"{b} failed ({done.returncode}): {done.stderr.strip()}")
    for b, t in times.items():
        print(f"{b}: median {statistics.median(t):.3f} s, spread {min(t):.3f}-{max(t):.3f} s ({runs} runs)")


if __name__ == "__main__":
    main()
