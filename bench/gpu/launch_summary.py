#!/usr/bin/env python3
"""Summary of `unveil_render_bench --cuda-launch` JSON lines (call.sh's launch and order parts): per variant, every
shape's kernel median against the default 16x8:6's, its registers, spills, resident blocks and image identity, and
with --cuda-block-times how the card scheduled its blocks; then the share of the texture-fetch ceiling without
skipping at 1920x1080."""
import json
import sys

DEFAULT = "16x8:6"


def main(path):
    ceiling = None
    rows = []
    for line in open(path):
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        if r.get("kind") == "textureCeiling":
            ceiling = r["fetchesPerSecond"]
        elif r.get("kind") == "frame":
            rows.append(r)
    if ceiling:
        print(f"texture-fetch ceiling: {ceiling / 1e9:.1f} G fetches/s (1920x1080 x 512 coherent trilinear fetches)")
    variants = {}
    for r in rows:
        key = (r["width"], r["height"], r["lens"], r["shading"], r["skipping"])
        variants.setdefault(key, []).append(r)
    differing = []
    for (w, h, lens, shading, skipping), shapes in variants.items():
        base = next((s["medianMs"] for s in shapes if s.get("launch") == DEFAULT), None)
        print(f"-- {w}x{h} lens {'on' if lens else 'off'} shading {'on' if shading else 'off'} "
              f"skipping {'on' if skipping else 'off'}")
        for s in sorted(shapes, key=lambda s: s["medianMs"]):
            ratio = f"{s['medianMs'] / base:.3f}x" if base else "-"
            same = s.get("sameImageAsDefault")
            if same is False:
                differing.append((w, h, lens, skipping, s.get("launch")))
            print(f"  {s.get('launch', '?'):>14} {s['medianMs']:7.3f} ms {ratio:>7} of default  "
                  f"regs {s.get('registers', '?'):>3} spill {s.get('localBytes', '?'):>3} B "
                  f"blocks/SM {s.get('activeBlocksPerSm', '?'):>2}  ceiling {s.get('fractionOfCeiling', 0) * 100:5.1f} % "
                  f"(samples {s.get('samplesFractionOfCeiling', 0) * 100:5.1f} %)  same image {same}")
            b = s.get("blocks")
            if b:
                top = b["longest"][0] if b.get("longest") else {}
                print(f"  {'':>14} blocks {b['count']} on {b['sms']} SMs: span {b['spanMs']:.3f} ms, mean block "
                      f"{b['meanBlockMs']:.3f} ms, longest {top.get('ms', 0):.3f} ms (tile {top.get('tileX')},"
                      f"{top.get('tileY')} started at {top.get('startMs', 0):.3f} ms), latest start "
                      f"{b['latestStartMs']:.3f} ms, first SM done {b['firstSmDoneMs']:.3f} ms, half the SMs done "
                      f"{b['halfSmsDoneMs']:.3f} ms, tail {b['tailMs']:.3f} ms")
    print("-- share of the texture-fetch ceiling without skipping, 1920x1080, shading on (goal >= 70 %):")
    for (w, h, lens, shading, skipping), shapes in variants.items():
        if (w, h) != (1920, 1080) or skipping:
            continue
        for s in shapes:
            if s.get("launch") == DEFAULT or len(shapes) == 1:
                best = max(shapes, key=lambda s: s.get("fractionOfCeiling", 0))
                print(f"  lens {'on' if lens else 'off'}: {DEFAULT} fetches {s.get('fractionOfCeiling', 0) * 100:.1f} %, "
                      f"samples {s.get('samplesFractionOfCeiling', 0) * 100:.1f} %; best shape {best.get('launch')} "
                      f"fetches {best.get('fractionOfCeiling', 0) * 100:.1f} %")
    if differing:
        print(f"IMAGES DIFFER from {DEFAULT}'s: {differing}")
    elif rows:
        print(f"every shape's image equals {DEFAULT}'s byte for byte ({len(rows)} lines)")
    else:
        print("no frame lines")


if __name__ == "__main__":
    main(sys.argv[1])
