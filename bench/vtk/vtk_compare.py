# VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper) on a volume with unveil's view: median ms per frame.
"""Renders the raw volume written by unveil_export_raw with VTK's fixed-point CPU ray caster, using the same
camera, image size, sample distance, transfer function and Blinn-Phong head light as unveil's render benchmark
(the demo bag's default view, or --view: an unveil view description), and prints one JSON line per shading
variant.

Run it with Debian's python3 (python3-vtk9) under a virtual X server: VTK draws the mapper's image through
OpenGL even though the ray casting itself runs on the CPU.

    xvfb-run -a /usr/bin/python3 bench/vtk/vtk_compare.py --volume /tmp/bag --frames 5

--write-view FILE writes the same camera as an unveil view description, for `unveil render --view FILE`.
--compare A.png B.png prints how far two images are apart (mean level difference per RGB channel, the share of
channel values more than 8 levels apart, the largest difference) and exits.
"""

import argparse
import json
import math
import statistics
import sys
import time

import vtk

# The scenes' constants are real_views.py's (it needs no VTK): unveil's "baggage" preset, default shading and
# demoBagDefaultCamera().
from real_views import BAGGAGE, DEMO_CAMERA, FOV_Y_DEGREES, SHADING

AMBIENT, DIFFUSE, SPECULAR, SHININESS = (SHADING[k] for k in ("ambient", "diffuse", "specular", "shininess"))
CENTER = DEMO_CAMERA["center"]
VIEW_DIRECTION = DEMO_CAMERA["direction"]
EYE_DISTANCE_MM = DEMO_CAMERA["distanceMm"]
UP = (0.0, 0.0, 1.0)
STEP_VOXELS = 0.5


def default_eye():
    norm = math.sqrt(sum(c * c for c in VIEW_DIRECTION))
    return tuple(c + d / norm * EYE_DISTANCE_MM for c, d in zip(CENTER, VIEW_DIRECTION))


def write_unveil_view(path, width, height, shading):
    view = {
        "width": width,
        "height": height,
        "camera": {"eye": list(default_eye()), "center": list(CENTER), "up": list(UP), "fovYDegrees": FOV_Y_DEGREES},
        "transferFunction": {"preset": "baggage"},
        "shading": {"enabled": shading, "ambient": AMBIENT, "diffuse": DIFFUSE, "specular": SPECULAR,
                    "shininess": SHININESS},
        "stepVoxels": STEP_VOXELS,
        "background": [0, 0, 0],
    }
    with open(path, "w") as f:
        json.dump(view, f, indent=2)
        f.write("\n")


def read_view(path):
    """The parts of an unveil view description that the VTK scene needs (the file's other keys are unveil's)."""
    with open(path) as f:
        view = json.load(f)
    tf = view["transferFunction"]
    if "points" not in tf:
        sys.exit(path + ": the transfer function must be given as points")
    camera = view["camera"]
    return {
        "width": view.get("width"),
        "height": view.get("height"),
        "points": [(p["value"], *p["rgba"]) for p in sorted(tf["points"], key=lambda p: p["value"])],
        "shading": view.get("shading", {}),
        "stepVoxels": view.get("stepVoxels", STEP_VOXELS),
        "background": view.get("background", [0, 0, 0]),
        "eye": camera["eye"],
        "center": camera["center"],
        "up": camera.get("up", UP),
        "fovYDegrees": camera.get("fovYDegrees", FOV_Y_DEGREES),
    }


def default_scene():
    return {"points": BAGGAGE, "shading": {}, "stepVoxels": STEP_VOXELS, "background": [0, 0, 0],
            "eye": default_eye(), "center": CENTER, "up": UP, "fovYDegrees": FOV_Y_DEGREES}


VTK_TYPES = {"uint16": "SetDataScalarTypeToUnsignedShort", "uint8": "SetDataScalarTypeToUnsignedChar",
             "float32": "SetDataScalarTypeToFloat"}


def load_volume(prefix):
    """Reads PREFIX.raw (uint8, uint16 or float32, x fastest) described by PREFIX.json; voxel centres sit at
    (i + 0.5) * spacing in unveil's world, so the VTK origin is half a voxel."""
    with open(prefix + ".json") as f:
        header = json.load(f)
    if header["type"] not in VTK_TYPES:
        sys.exit("unsupported voxel type " + header["type"])
    nx, ny, nz = header["dims"]
    spacing = header["spacingMm"]
    reader = vtk.vtkImageReader2()
    reader.SetFileName(prefix + ".raw")
    reader.SetFileDimensionality(3)
    getattr(reader, VTK_TYPES[header["type"]])()
    reader.SetDataByteOrderToLittleEndian()
    reader.SetNumberOfScalarComponents(1)
    reader.SetFileLowerLeft(True)  # rows in file order: no vertical flip
    reader.SetDataExtent(0, nx - 1, 0, ny - 1, 0, nz - 1)
    reader.SetDataSpacing(*spacing)
    reader.SetDataOrigin(*(0.5 * s for s in spacing))
    reader.Update()
    return reader, header


def make_property(header, shading, scene):
    lo, hi = header["valueRange"]
    color = vtk.vtkColorTransferFunction()
    opacity = vtk.vtkPiecewiseFunction()
    for value, r, g, b, a in scene["points"]:
        raw = lo + value * (hi - lo)
        color.AddRGBPoint(raw, r, g, b)
        opacity.AddPoint(raw, a)
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(color)
    prop.SetScalarOpacity(opacity)
    # unveil's opacity is per step of one voxel (the smallest spacing); VTK's is per ScalarOpacityUnitDistance.
    prop.SetScalarOpacityUnitDistance(min(header["spacingMm"]))
    prop.SetInterpolationTypeToLinear()
    prop.SetShade(shading)
    params = scene["shading"]
    prop.SetAmbient(params.get("ambient", AMBIENT))
    prop.SetDiffuse(params.get("diffuse", DIFFUSE))
    prop.SetSpecular(params.get("specular", SPECULAR))
    prop.SetSpecularPower(params.get("shininess", SHININESS))
    return prop


def make_scene(reader, header, shading, width, height, threads, scene):
    step_mm = scene["stepVoxels"] * min(header["spacingMm"])
    mapper = vtk.vtkFixedPointVolumeRayCastMapper()
    mapper.SetInputConnection(reader.GetOutputPort())
    mapper.SetBlendModeToComposite()
    mapper.AutoAdjustSampleDistancesOff()
    mapper.LockSampleDistanceToInputSpacingOff()
    mapper.SetSampleDistance(step_mm)
    mapper.SetInteractiveSampleDistance(step_mm)
    mapper.SetImageSampleDistance(1.0)
    mapper.SetMinimumImageSampleDistance(1.0)
    mapper.SetMaximumImageSampleDistance(1.0)
    if threads:
        mapper.SetNumberOfThreads(threads)

    volume = vtk.vtkVolume()
    volume.SetMapper(mapper)
    volume.SetProperty(make_property(header, shading, scene))

    renderer = vtk.vtkRenderer()
    renderer.SetBackground(*scene["background"])
    renderer.AddVolume(volume)
    # A head light: at the camera, white, intensity 1, like unveil's. VTK's shading takes the ambient term from the
    # lights' ambient colour, black in the light VTK makes by itself (no ambient light at all); unveil's ambient
    # coefficient lights the sample's own colour.
    light = vtk.vtkLight()
    light.SetLightTypeToHeadlight()
    light.SetColor(1.0, 1.0, 1.0)
    light.SetAmbientColor(1.0, 1.0, 1.0)
    light.SetIntensity(1.0)
    renderer.AddLight(light)
    renderer.SetTwoSidedLighting(True)
    camera = renderer.GetActiveCamera()
    camera.SetPosition(*scene["eye"])
    camera.SetFocalPoint(*scene["center"])
    camera.SetViewUp(*scene["up"])
    camera.SetViewAngle(scene["fovYDegrees"])
    renderer.ResetCameraClippingRange()

    window = vtk.vtkRenderWindow()
    window.SetSize(width, height)
    window.SetMultiSamples(0)
    window.AddRenderer(renderer)
    return window, renderer, mapper


def save_png(window, path):
    grab = vtk.vtkWindowToImageFilter()
    grab.SetInput(window)
    grab.ReadFrontBufferOff()
    grab.Update()
    writer = vtk.vtkPNGWriter()
    writer.SetFileName(path)
    writer.SetInputConnection(grab.GetOutputPort())
    writer.Write()


def read_rgb(path):
    import numpy
    from vtk.util import numpy_support

    reader = vtk.vtkPNGReader()
    reader.SetFileName(path)
    reader.Update()
    image = reader.GetOutput()
    w, h, _ = image.GetDimensions()
    pixels = numpy_support.vtk_to_numpy(image.GetPointData().GetScalars())
    return pixels.reshape(h, w, -1)[:, :, :3].astype(numpy.int32)


def compare(a_path, b_path):
    import numpy

    a, b = read_rgb(a_path), read_rgb(b_path)
    if a.shape != b.shape:
        sys.exit(f"{a_path} and {b_path} differ in size: {a.shape} against {b.shape}")
    diff = numpy.abs(a - b)
    return {"kind": "imageDifference", "a": a_path, "b": b_path, "meanLevels": float(diff.mean()),
            "shareAbove8": float((diff > 8).mean()), "maxLevels": int(diff.max()),
            "meanA": float(a.mean()), "meanB": float(b.mean())}


def bench(reader, header, shading, args, scene):
    window, renderer, mapper = make_scene(reader, header, shading, args.width, args.height, args.threads, scene)
    camera = renderer.GetActiveCamera()
    start = time.perf_counter()
    window.Render()  # first frame: builds VTK's tables (and its gradient volume when shading)
    first_ms = (time.perf_counter() - start) * 1e3
    window.Render()  # warm-up
    if args.png:
        save_png(window, args.png.replace("SHADING", "shaded" if shading else "unshaded"))
    wall, cpu, mapper_ms = [], [], []
    for i in range(args.frames):
        # A 0.01 degree turn back and forth makes every frame a new view, so each one casts all its rays.
        camera.Azimuth(0.01 if i % 2 == 0 else -0.01)
        renderer.ResetCameraClippingRange()
        start, start_cpu = time.perf_counter(), time.process_time()
        window.Render()
        wall.append((time.perf_counter() - start) * 1e3)
        cpu.append((time.process_time() - start_cpu) * 1e3)  # all threads of this process
        mapper_ms.append(mapper.GetTimeToDraw() * 1e3)
    median = statistics.median(wall)
    return {
        "kind": "frame",
        "renderer": "vtkFixedPointVolumeRayCastMapper",
        "vtk": vtk.vtkVersion.GetVTKVersion(),
        "width": args.width,
        "height": args.height,
        "shading": shading,
        "threads": mapper.GetNumberOfThreads(),
        "sampleDistanceMm": mapper.GetSampleDistance(),
        "firstFrameMs": first_ms,
        "medianMs": median,
        "minMs": min(wall),
        "mapperMedianMs": statistics.median(mapper_ms),
        "cpuMsPerFrame": statistics.median(cpu),
        "fps": 1e3 / median,
        "framesMs": wall,
    }


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--volume", help="prefix of PREFIX.raw and PREFIX.json from unveil_export_raw")
    parser.add_argument("--frames", type=int, default=5)
    parser.add_argument("--width", type=int, default=0, help="default: the view's, else 1280")
    parser.add_argument("--height", type=int, default=0, help="default: the view's, else 720")
    parser.add_argument("--shading", choices=["on", "off", "both"], default="both")
    parser.add_argument("--threads", type=int, default=0, help="ray casting threads (0: VTK's default, all cores)")
    parser.add_argument("--png", help="save the warm-up frame; SHADING in the name becomes shaded/unshaded")
    parser.add_argument("--write-view", help="write the camera as an unveil view description and exit")
    parser.add_argument("--view-shading", choices=["on", "off"], default="on", help="shading in --write-view")
    parser.add_argument("--view", help="an unveil view description: camera, transfer function (points), shading, "
                        "step, background and (unless --width/--height are given) size")
    parser.add_argument("--compare", nargs=2, metavar="PNG", help="print how far two images are apart and exit")
    args = parser.parse_args()

    if args.compare:
        print(json.dumps(compare(*args.compare)))
        return
    scene = default_scene()
    if args.view:
        scene = read_view(args.view)
        args.width = args.width or scene["width"] or 1280
        args.height = args.height or scene["height"] or 720
    args.width = args.width or 1280
    args.height = args.height or 720
    if args.write_view:
        write_unveil_view(args.write_view, args.width, args.height, args.view_shading == "on")
        return
    if not args.volume:
        parser.error("--volume is required")
    reader, header = load_volume(args.volume)
    for shading in {"on": [True], "off": [False], "both": [False, True]}[args.shading]:
        print(json.dumps(bench(reader, header, shading, args, scene)), flush=True)


if __name__ == "__main__":
    main()
