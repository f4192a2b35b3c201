# Turns the JSON lines of unveil_render_bench, unveil_cpu_time.py and vtk_compare.py into the comparison table.
"""Usage: summarize.py --unveil FILE --vtk FILE [--unveil FILE ...] [--cpu FILE]
       summarize.py --real OUT      (run_real.sh's folder: one row per scene and transfer function)

Each file may hold several rounds; a variant's wall-clock figure is the median over its rounds of the
per-round median frame time. Ratios are VTK / unveil for the same shading (above 1: unveil is faster), from
wall-clock times and from CPU time per frame (all threads), which a shared machine disturbs much less."""

import argparse
import json
import statistics
import sys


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


def real_table(out):
    """The run_real.sh table: per scene and transfer function, VTK's and each unveil build's median wall-clock and
    CPU ms per frame over the rounds, the ratios VTK / unveil (per-round CPU ratios' range in brackets), and how far
    each unveil image is from VTK's (mean level difference per channel)."""
    frames = read_lines([out + "/frames.jsonl"], "frame")
    images = read_lines([out + "/images.jsonl"], "imageDifference")
    renderers = []
    for j in frames:
        if j["renderer"] != "vtk" and j["renderer"] not in renderers:
            renderers.append(j["renderer"])
    rows = []
    for j in frames:
        if (j["scene"], j["tf"]) not in rows:
            rows.append((j["scene"], j["tf"]))
    by = group(frames, lambda j: (j["scene"], j["tf"], j["renderer"]))
    diff = {(j["scene"], j["tf"], j["renderer"], j["against"]): j for j in images}
    loads = [float(j["load"]) for j in frames if "load" in j]

    header = "| scene | TF | VTK ms | VTK CPU ms |"
    rule = "|---|---|---:|---:|"
    for r in renderers:
        header += f" {r} ms | {r} CPU ms | wall ratio | CPU ratio (rounds) | image vs VTK |"
        rule += "---:|---:|---:|---:|---:|"
    print(header)
    print(rule)
    for scene, tf in rows:
        vtk = by.get((scene, tf, "vtk"), [])
        if not vtk:
            continue
        vtk_wall = statistics.median(j["medianMs"] for j in vtk)
        vtk_cpu = statistics.median(j["cpuMsPerFrame"] for j in vtk)
        vtk_by_round = {j["round"]: j["cpuMsPerFrame"] for j in vtk}
        line = f"| {scene} | {tf} | {vtk_wall:.0f} | {vtk_cpu:.0f} |"
        for r in renderers:
            mine = by.get((scene, tf, r), [])
            if not mine:
                line += " — | — | — | — | — |"
                continue
            wall = statistics.median(j["medianMs"] for j in mine)
            cpu = statistics.median(j["cpuMsPerFrame"] for j in mine)
            per_round = [vtk_by_round[j["round"]] / j["cpuMsPerFrame"] for j in mine if j["round"] in vtk_by_round]
            spread = f" ({min(per_round):.2f}–{max(per_round):.2f})" if len(per_round) > 1 else ""
            d = diff.get((scene, tf, r, "vtk"))
            image = f"{d['meanLevels']:.2f}" if d else "—"
            line += (f" {wall:.0f} | {cpu:.0f} | {vtk_wall / wall:.2f} | **{vtk_cpu / cpu:.2f}**{spread} | {image} |")
        print(line)
    if loads:
        print(f"\nLoad average (1 min) at the runs: {min(loads):.2f} to {max(loads):.2f}.")
    for (scene, tf, r, against), d in diff.items():
        if against != "vtk":
            print(f"- {r} against {against}, {scene} {tf}: mean {d['meanLevels']:.3f} levels, "
                  f"{100 * d['shareAbove8']:.3f} % of channel values by more than 8, max {d['maxLevels']}")


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--real":
        real_table(sys.argv[2])
        return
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
