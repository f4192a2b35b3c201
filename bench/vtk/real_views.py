# The real-scan scenes of the VTK comparison: which volume, and the view (camera, transfer function) of each.
"""Usage: real_views.py list
       real_views.py write SCENE TF HEADER.json VIEW.json [--unshaded]

`list` prints one line per scene: NAME SOURCE, where SOURCE is what unveil_export_raw and --volume read (PACK
stands for the bag that run_real.sh packs from examples/packs/real-items-bag.json). `write` writes the unveil view
description (1280x720, shading on, step 0.5 voxel, black background) of scene SCENE with transfer function TF
(opaque or translucent) for the volume described by HEADER.json (unveil_export_raw's), for `unveil render --view`,
`unveil_render_bench --view` and `vtk_compare.py --view` alike; --unshaded turns shading off in it.

Transfer functions are points over the volume's normalised value range (unveil's valueMin to valueMax, which the
export writes as valueRange): `opaque` rises to opacity 0.8 or more shortly above the first visible value, as
surfaces; `translucent` keeps opacity at or below 0.05 over the whole range, so early ray termination rarely
ends a ray. Opacity is per voxel-length step (the smallest spacing), as everywhere in unveil."""

import json
import math
import sys

# (name, source, first visible normalised value, where it is fully opaque). The first visible value leaves air
# and scanner noise clear: below it lie 82 % (engine, value < 0.3 of 255), the air and lung of the chest CT
# (HU < -205), the air around the head (< 0.1, skin is at 500 of 3926).
SCENES = [
    ("demo", "demo:256", 0.08, None),
    ("engine", "ct/vtk-js-datasets/engine.vti", 0.30, 0.45),
    ("chest", "ct/lung_ct_cptac-lscc_C3N-00247", 0.20, 0.26),
    ("head", "ct/headsq_quarter/quarter.nhdr", 0.10, 0.16),
    ("pack", "PACK", 0.08, None),
]

# unveil's "baggage" preset (render/view/transfer_function_points.cpp): value, r, g, b, opacity.
BAGGAGE = [
    (0.00, 0.00, 0.00, 0.00, 0.000),
    (0.08, 0.00, 0.00, 0.00, 0.000),
    (0.12, 0.95, 0.55, 0.15, 0.010),
    (0.30, 1.00, 0.60, 0.10, 0.030),
    (0.40, 0.90, 0.70, 0.20, 0.040),
    (0.46, 0.35, 0.95, 0.35, 0.550),
    (0.62, 0.30, 1.00, 0.40, 0.650),
    (0.72, 0.25, 0.60, 1.00, 0.800),
    (1.00, 0.20, 0.45, 1.00, 0.950),
]
TRANSLUCENT_MAX = 0.05

# The default shading (render/core/transfer_function.h) and demoBagDefaultCamera() (render/demo/demo_bag.cpp).
SHADING = {"enabled": True, "ambient": 0.25, "diffuse": 0.7, "specular": 0.3, "shininess": 32.0}
DEMO_CAMERA = {"center": (300.0, 300.0, 290.0), "direction": (0.3, -1.0, 0.55), "distanceMm": 1150.0}
# Other volumes: looked at from this direction, from 1.5 times their diagonal (the whole box in the 40 degree view).
VIEW_DIRECTION = (0.4, -1.0, 0.5)
DISTANCE_PER_DIAGONAL = 1.5
FOV_Y_DEGREES = 40.0


def points(name, tf, clear, opaque):
    if name in ("demo", "pack"):
        rows = [(v, r, g, b, a if tf == "opaque" else min(a, TRANSLUCENT_MAX)) for v, r, g, b, a in BAGGAGE]
    elif tf == "opaque":
        rows = [(0.0, 0, 0, 0, 0), (clear, 0.55, 0.25, 0.15, 0.0), (opaque, 0.9, 0.6, 0.45, 0.8),
                (1.0, 1.0, 1.0, 0.95, 0.95)]
    else:
        mid = clear + 0.5 * (1.0 - clear)
        rows = [(0.0, 0, 0, 0, 0), (clear, 0.55, 0.25, 0.15, 0.0), (opaque, 0.9, 0.6, 0.45, 0.01),
                (mid, 0.95, 0.85, 0.7, 0.03), (1.0, 1.0, 1.0, 0.95, TRANSLUCENT_MAX)]
    return [{"value": v, "rgba": [r, g, b, a]} for v, r, g, b, a in rows]


def camera(name, header):
    if name == "demo":
        center, direction, distance = DEMO_CAMERA["center"], DEMO_CAMERA["direction"], DEMO_CAMERA["distanceMm"]
    else:
        extent = [n * s for n, s in zip(header["dims"], header["spacingMm"])]
        center = [0.5 * e for e in extent]
        direction = VIEW_DIRECTION
        distance = DISTANCE_PER_DIAGONAL * math.sqrt(sum(e * e for e in extent))
    norm = math.sqrt(sum(c * c for c in direction))
    eye = [c + d / norm * distance for c, d in zip(center, direction)]
    return {"eye": eye, "center": list(center), "up": [0.0, 0.0, 1.0], "fovYDegrees": FOV_Y_DEGREES}


def main():
    if len(sys.argv) == 2 and sys.argv[1] == "list":
        for name, source, _, _ in SCENES:
            print(name, source)
        return
    unshaded = sys.argv[6:] == ["--unshaded"]
    if len(sys.argv) != 6 + unshaded or sys.argv[1] != "write" or sys.argv[3] not in ("opaque", "translucent"):
        sys.exit(__doc__)
    name, tf, header_path, out = sys.argv[2:6]
    scene = {s[0]: s for s in SCENES}.get(name) or sys.exit("unknown scene " + name)
    with open(header_path) as f:
        header = json.load(f)
    view = {"width": 1280, "height": 720, "camera": camera(name, header),
            "transferFunction": {"points": points(name, tf, scene[2], scene[3])},
            "shading": dict(SHADING, enabled=not unshaded),
            "stepVoxels": 0.5, "background": [0, 0, 0]}
    with open(out, "w") as f:
        json.dump(view, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
