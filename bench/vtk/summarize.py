# Turns the JSON lines of unveil_render_bench, unveil_cpu_time.py and vtk_compare.py into the comparison table.
"""Usage: summarize.py --unveil FILE --vtk FILE [--unveil FILE ...] [--cpu FILE]

Each file may hold several rounds; a variant's wall-clock figure is the median over its rounds of the
per-round median frame time. Ratios are VTK / unveil for the same shading (above 1: unveil is faster), from
wall-clock times and from CPU time per frame (all threads), which a shared machine disturbs much less."""

import argparse
import json
import statistics


def read_lines(paths, kind):
    lines = []
    for path in paths:
        with open(path) as f:
            lines += [j for j in (json.loads(l) for l in f if l.strip().startswith("{")) if j.get("kind") == kind]
    return lines


def group(lines, key):
    groups = {}
    for line in lines:
        groups.setdefault(key(line), []).append(line)
    return groups


def on_off(flag):
    return "on" if flag else "off"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--unveil", action="append", default=[], help="unveil_render_bench output")
    parser.add_argument("--vtk", action="append", default=[], help="vtk_compare.py output")
    parser.add_argument("--cpu", action="append", default=[], help="unveil_cpu_time.py output")
    args = parser.parse_args()

    variant = lambda j: (j["lens"], j["shading"], j["skipping"])
    unveil = group(read_lines(args.unveil, "frame"), variant)
    unveil_cpu = {k: statistics.median(j["cpuMsPerFrame"] for j in v)
                  for k, v in group(read_lines(args.cpu, "cpu"), variant).items()}
    vtk = group(read_lines(args.vtk, "frame"), lambda j: j["shading"])
    vtk_ms = {s: statistics.median(j["medianMs"] for j in v) for s, v in vtk.items()}
    vtk_cpu = {s: statistics.median(j["cpuMsPerFrame"] for j in v) for s, v in vtk.items() if "cpuMsPerFrame" in v[0]}

    def fmt(value, digits=0):
        return "—" if value is None else f"{value:.{digits}f}"

    print("| renderer | lens | shading | skipping | ms/frame | fps | Msamples/s | rounds | CPU ms/frame "
          "| VTK/unveil (wall) | VTK/unveil (CPU) |")
    print("|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for shading in (False, True):
        if shading in vtk_ms:
            ms = vtk_ms[shading]
            print(f"| VTK {vtk[shading][0]['vtk']} fixed-point | off | {on_off(shading)} | built in | {ms:.0f} "
                  f"| {1e3 / ms:.2f} | n/a | {len(vtk[shading])} | {fmt(vtk_cpu.get(shading))} | 1.00 | 1.00 |")
        for lens in (False, True):
            for skipping in (False, True):
                frames = unveil.get((lens, shading, skipping))
                if not frames:
                    continue
                ms = statistics.median(j["medianMs"] for j in frames)
                cpu = unveil_cpu.get((lens, shading, skipping))
                msamples = frames[0]["samples"] / (ms * 1e3)
                wall_ratio = vtk_ms[shading] / ms if shading in vtk_ms and not lens else None
                cpu_ratio = vtk_cpu[shading] / cpu if cpu and shading in vtk_cpu and not lens else None
                print(f"| unveil CPU | {on_off(lens)} | {on_off(shading)} | {on_off(skipping)} | {ms:.0f} "
                      f"| {1e3 / ms:.2f} | {msamples:.1f} | {len(frames)} | {fmt(cpu)} | {fmt(wall_ratio, 2)} "
                      f"| {fmt(cpu_ratio, 2)} |")


if __name__ == "__main__":
    main()
