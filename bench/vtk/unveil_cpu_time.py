# CPU time per frame (all threads) of unveil_render_bench per variant: two runs differing only in frame count.
"""Usage: unveil_cpu_time.py BENCH FRAMES [--lens off|on]

The machine may be shared, which stretches wall-clock times; the processor time a frame consumes is much less
sensitive to that. Each variant runs once with 1 timed frame and once with 1 + FRAMES; the difference in the
children's user + system time, divided by FRAMES, is its CPU time per frame (volume set-up and warm-up cancel)."""

import json
import os
import resource
import subprocess
import sys


def child_cpu_seconds():
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run(bench, frames, lens, shading, skipping):
    before = child_cpu_seconds()
    subprocess.run([bench, "--backend", "cpu", "--volume", "demo:256", "--sizes", "1280x720", "--frames", str(frames),
                    "--lens", lens, "--shading", shading, "--skipping", skipping],
                   check=True, stdout=subprocess.DEVNULL)
    return child_cpu_seconds() - before


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    bench, frames = sys.argv[1], int(sys.argv[2])
    lens = sys.argv[4] if len(sys.argv) > 4 and sys.argv[3] == "--lens" else "off"
    for shading in ("off", "on"):
        for skipping in ("off", "on"):
            short = run(bench, 1, lens, shading, skipping)
            long = run(bench, 1 + frames, lens, shading, skipping)
            print(json.dumps({"kind": "cpu", "lens": lens == "on", "shading": shading == "on",
                              "skipping": skipping == "on", "cpuMsPerFrame": max(long - short, 0.0) * 1e3 / frames,
                              "threads": os.cpu_count()}), flush=True)


if __name__ == "__main__":
    main()
