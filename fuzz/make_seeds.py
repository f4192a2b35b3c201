#!/usr/bin/env python3
"""Writes the fuzz seed corpora (fuzz/corpus/TARGET/) from small pieces of ../shared/data and PROTOCOL.md.

Deterministic: the same data give the same seeds. OpenVDB seeds come from fuzz/make_vdb_seeds.cpp instead.
Usage: fuzz/make_seeds.py [SHARED_DATA_DIR]
"""
import gzip
import json
import os
import re
import struct
import sys
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = sys.argv[1] if len(sys.argv) > 1 else os.path.join(ROOT, "..", "shared", "data")
OUT = os.path.join(ROOT, "fuzz", "corpus")
SEPARATOR = b"\n--unveil-file--\n"  # fuzz/fuzz_files.h: between the files of one input


def read(relative):
    with open(os.path.join(DATA, relative), "rb") as f:
        return f.read()


def put(target, name, data):
    folder = os.path.join(OUT, target)
    os.makedirs(folder, exist_ok=True)
    with open(os.path.join(folder, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def tree(*files):
    return SEPARATOR.join(files)


def gz(data):
    # mtime 0: the same bytes every run.
    return gzip.compress(data, compresslevel=9, mtime=0)


# ---- Voxel crops of real scans ----

def tooth_crop(n=8):
    """An n^3 uint8 block from the middle of the tooth CT (tooth.nrrd, raw, 103 x 94 x 161)."""
    data = read("ct/vtk-js-datasets/tooth.nrrd")
    offset = data.index(b"\n\n") + 2
    nx, ny, nz = 103, 94, 161
    x0, y0, z0 = 40, 40, 70
    out = bytearray()
    for z in range(z0, z0 + n):
        for y in range(y0, y0 + n):
            start = offset + (z * ny + y) * nx + x0
            out += data[start:start + n]
    return bytes(out)


def tooth_header():
    data = read("ct/vtk-js-datasets/tooth.nrrd")
    return data[:data.index(b"\n\n") + 1].decode("latin-1")


def headsq_slice(k, n=8):
    """An n x n int16 little-endian block of headsq slice k (quarter.k: 64 x 64)."""
    data = read("ct/headsq_quarter/quarter.%d" % k)
    out = bytearray()
    for y in range(28, 28 + n):
        out += data[(y * 64 + 28) * 2:(y * 64 + 28 + n) * 2]
    return bytes(out)


def swap16(data):
    return b"".join(data[i + 1:i + 2] + data[i:i + 1] for i in range(0, len(data), 2))


def nrrd_seeds():
    header = tooth_header()
    crop = tooth_crop()
    small = re.sub(r"sizes: .*", "sizes: 8 8 8", header)
    put("nrrd_attached", "tooth-8.nrrd", small.encode() + b"\n" + crop)
    put("nrrd_attached", "tooth-8-gzip.nrrd",
        re.sub(r"encoding: .*", "encoding: gzip", small).encode() + b"\n" + gz(crop))
    slab = headsq_slice(40) + headsq_slice(41)
    put("nrrd_attached", "headsq-be-directions.nrrd",
        b"NRRD0005\n# headsq slices 40-41\ntype: short\ndimension: 3\nspace: right-anterior-superior\n"
        b"sizes: 8 8 2\nspace directions: (3.2,0,0) (0,3.2,0) (0,0,1.5)\nspace units: \"mm\" \"mm\" \"mm\"\n"
        b"endian: big\nencoding: raw\n\n" + swap16(slab))
    put("nrrd_attached", "headsq-channel-byteskip.nrrd",
        b"NRRD0004\ntype: int16\ndimension: 4\nsizes: 1 8 8 2\nspacings: NaN 3.2 3.2 1.5\nendian: little\n"
        b"encoding: raw\nbyte skip: -1\nkinds: scalar domain domain domain\n\n" + b"junk" + slab)
    put("nrrd_attached", "headsq-gzip-skip.nrrd",
        b"NRRD0004\ntype: float\ndimension: 3\nsizes: 8 8 1\nendian: little\nencoding: gz\nbyte skip: 4\n\n" +
        gz(b"skip" + b"".join(struct.pack("<f", v) for v in struct.unpack("<64h", headsq_slice(40)))))

    slices = [headsq_slice(k) for k in (1, 2, 3)]
    base = "NRRD0004\ntype: short\ndimension: 3\nsizes: 8 8 3\nspacings: 3.2 3.2 1.5\nendian: little\n"
    put("nrrd_detached", "headsq-pattern.nhdr",
        tree((base + "encoding: raw\ndata file: d%d 1 3 1\n").encode(), *slices))
    put("nrrd_detached", "headsq-list.nhdr",
        tree((base + "encoding: raw\ndata file: LIST 2\nd1\nd2\nd3\n").encode(), *slices))
    put("nrrd_detached", "headsq-single.nhdr",
        tree((base + "encoding: raw\ndata file: d1\n").encode(), b"".join(slices)))
    put("nrrd_detached", "headsq-gzip-single.nhdr",
        tree((base + "encoding: gzip\ndata file: d1\n").encode(), gz(b"".join(slices))))
    put("nrrd_detached", "headsq-gzip-pattern-down.nhdr",
        tree((base + "encoding: gzip\ndata file: d%01d 3 1 -1 2\n").encode(), *[gz(s) for s in reversed(slices)]))
    put("nrrd_detached", "headsq-lineskip.nhdr",
        tree((base + "encoding: raw\nline skip: 1\nbyte skip: 2\ndata file: d1\n").encode(),
             b"a line of text\n" + b"xx" + b"".join(slices)))


def metaimage_seeds():
    slab = headsq_slice(40) + headsq_slice(41)
    head = "ObjectType = Image\nNDims = 3\nDimSize = 8 8 2\nElementSpacing = 3.2 3.2 1.5\n"
    put("metaimage", "headsq-local.mha",
        (head + "ElementType = MET_SHORT\nElementByteOrderMSB = False\nElementDataFile = LOCAL\n").encode() + slab)
    put("metaimage", "headsq-detached.mhd",
        tree((head + "ElementType = MET_SHORT\nBinaryDataByteOrderMSB = True\nElementDataFile = d1\n").encode(),
             swap16(slab)))
    compressed = zlib.compress(slab, 9)
    put("metaimage", "headsq-zlib.mhd",
        tree((head + "ElementType = MET_SHORT\nCompressedData = True\nCompressedDataSize = %d\n"
              "ElementDataFile = d1\n" % len(compressed)).encode(), compressed))
    put("metaimage", "tooth-headersize.mha",
        b"NDims = 3\nDimSize = 8 8 8\nElementType = MET_UCHAR\nHeaderSize = -1\nElementDataFile = LOCAL\n" +
        b"pad" + tooth_crop())
    put("metaimage", "headsq-2d.mha",
        (("NDims = 2\nDimSize = 8 8\nElementSize = 3.2 3.2\nElementType = MET_FLOAT\nElementDataFile = LOCAL\n")
         .encode() + b"".join(struct.pack("<f", v) for v in struct.unpack("<64h", headsq_slice(40)))))


def base64(data):
    import base64 as b64
    return b64.b64encode(data).decode()


def vti_seeds():
    voxels = tooth_crop()

    def document(header_type, compressor, array, appended=b""):
        text = ('<?xml version="1.0"?>\n<VTKFile type="ImageData" version="1.0" byte_order="LittleEndian" '
                'header_type="%s"%s>\n  <ImageData WholeExtent="0 7 0 7 0 7" Origin="0 0 0" Spacing="1 1 1">\n'
                '    <Piece Extent="0 7 0 7 0 7">\n      <PointData Scalars="ImageFile">\n%s\n      </PointData>\n'
                '      <CellData>\n      </CellData>\n    </Piece>\n  </ImageData>\n' %
                (header_type, ' compressor="vtkZLibDataCompressor"' if compressor else "", array))
        if appended:
            return text.encode() + b'  <AppendedData encoding="raw">\n   _' + appended + b"\n  </AppendedData>\n</VTKFile>\n"
        return (text + "</VTKFile>\n").encode()

    def array(fmt, extra=""):
        return ('        <DataArray type="UInt8" Name="ImageFile" format="%s" RangeMin="0" RangeMax="255"%s>' %
                (fmt, extra))

    put("vti", "tooth-appended-raw-u32.vti",
        document("UInt32", False, array("appended", ' offset="0"') + "\n        </DataArray>",
                 struct.pack("<I", len(voxels)) + voxels))
    blocks = [voxels[:256], voxels[256:]]
    packed = [zlib.compress(b, 9) for b in blocks]
    put("vti", "tooth-appended-zlib-u64.vti",
        document("UInt64", True, array("appended", ' offset="0"') + "\n        </DataArray>",
                 struct.pack("<QQQ", 2, 256, 256) + b"".join(struct.pack("<Q", len(p)) for p in packed) +
                 b"".join(packed)))
    put("vti", "tooth-inline-base64-u64.vti",
        document("UInt64", False, array("binary") + "\n          " + base64(struct.pack("<Q", len(voxels))) +
                 base64(voxels) + "\n        </DataArray>"))
    put("vti", "tooth-inline-zlib-u32.vti",
        document("UInt32", True, array("binary") + "\n          " +
                 base64(struct.pack("<IIII", 2, 256, 256, len(packed[0])) + struct.pack("<I", len(packed[1]))) +
                 base64(b"".join(packed)) + "\n        </DataArray>"))


def nifti(samples, dims, datatype, bitpix, big_endian=False, slope=0.0, intercept=0.0):
    order = ">" if big_endian else "<"
    header = bytearray(352)
    struct.pack_into(order + "i", header, 0, 348)
    struct.pack_into(order + "8h", header, 40, len(dims), *dims, *([1] * (7 - len(dims))))
    struct.pack_into(order + "hh", header, 70, datatype, bitpix)
    struct.pack_into(order + "4f", header, 76, 1.0, 3.2, 3.2, 1.5)
    struct.pack_into(order + "fff", header, 108, 352.0, slope, intercept)
    header[344:348] = b"n+1\0"
    return bytes(header) + samples


def nifti_seeds():
    slab = headsq_slice(40) + headsq_slice(41)
    put("nifti", "headsq-int16.nii", nifti(slab, (8, 8, 2), 4, 16))
    put("nifti", "headsq-int16-be-scaled.nii", nifti(swap16(slab), (8, 8, 2), 4, 16, True, 0.5, -1024.0))
    put("nifti", "tooth-uint8.nii.gz", gz(nifti(tooth_crop(), (8, 8, 8), 2, 8)))


def raw_seeds():
    slab = headsq_slice(40) + headsq_slice(41)
    put("raw_sidecar", "headsq-int16.raw",
        tree(b'{"dims": [8, 8, 2], "type": "int16", "spacing": [3.2, 3.2, 1.5], "endian": "little"}', slab))
    put("raw_sidecar", "headsq-be-offset.raw",
        tree(b'{"dims": [8, 8, 2], "type": "int16", "endian": "big", "byteOffset": 4, "valueRange": [-1024, 3071]}',
             b"HEAD" + swap16(slab)))
    put("raw_sidecar", "tooth-uint8.raw", tree(b'{"dims": [8, 8, 8], "type": "uint8"}', tooth_crop()))


def dicom_slice(name, n=16):
    """A lung CT slice (explicit VR little endian, 512 x 512 uint16) cut to its first n x n pixels."""
    data = bytearray(read("ct/lung_ct_cptac-lscc_C3N-00247/" + name))
    for tag in (b"\x28\x00\x10\x00US\x02\x00", b"\x28\x00\x11\x00US\x02\x00"):  # Rows, Columns
        at = data.index(tag)
        data[at + 8:at + 10] = struct.pack("<H", n)
    pixel_tag = b"\xe0\x7f\x10\x00OW\x00\x00"
    at = data.rindex(pixel_tag)
    pixels = data[at + 12:]
    crop = b"".join(pixels[(y * 512) * 2:(y * 512 + n) * 2] for y in range(n))
    return bytes(data[:at + 8]) + struct.pack("<I", len(crop)) + crop


def dicom_seeds():
    put("dicom", "lung-16x16x3.dcm", tree(*[dicom_slice(s) for s in ("000075.dcm", "000096.dcm", "000038.dcm")]))
    put("dicom", "lung-16x16x1.dcm", dicom_slice("000075.dcm"))


# ---- Trajectories and streamlines ----

def aircraft_records(count=40):
    """The first records of a real traffic sample (pandas 'records' JSON), as JSON."""
    records = json.loads(gzip.decompress(read("trajectories/traffic_samples/gliders/luberon.json.gz")))
    if isinstance(records, dict):
        keys = list(records.keys())
        rows = [str(i) for i in sorted(int(k) for k in records[keys[0]].keys())][:count]
        return {k: {r: records[k][r] for r in rows} for k in keys}
    return records[:count]


def tracks_seeds():
    records = aircraft_records()
    text = json.dumps(records, separators=(",", ":")).encode()
    put("tracks_json", "luberon-records.json", text)
    put("tracks_gzip", "luberon-records.json.gz", gz(text))
    rows = records if isinstance(records, list) else []
    geo = "id,t,lat,lon,alt\n"
    metric = "id,t,x,y,z\n"
    for i, r in enumerate(rows):
        lat, lon, alt = r.get("latitude"), r.get("longitude"), r.get("altitude")
        if lat is None or lon is None or alt is None:
            continue
        ident = r.get("icao24", "a")
        geo += "%s,%d,%.5f,%.5f,%.1f\n" % (ident, i, lat, lon, alt * 0.3048)
        metric += "%s,%d,%.1f,%.1f,%.1f\n" % (ident, i, lon * 1000, lat * 1000, alt)
    put("tracks_csv", "luberon-geo.csv", geo)
    put("tracks_csv", "luberon-metric.csv", metric)
    line = [[r["longitude"], r["latitude"], r["altitude"] * 0.3048] for r in rows
            if r.get("latitude") is not None and r.get("longitude") is not None and r.get("altitude") is not None]
    feature = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"id": "glider"}, "geometry": {"type": "LineString", "coordinates": line[:20]}},
        {"type": "Feature", "properties": {}, "geometry": {"type": "MultiLineString",
                                                           "coordinates": [line[20:30], line[30:]]}}]}
    put("tracks_json", "luberon.geojson.json", json.dumps(feature))
    put("tracks_gzip", "luberon.geojson.json.gz", gz(json.dumps(feature).encode()))
    readsb = json.loads(read("trajectories/traffic_samples/readsb/trace_full_ac671b.json"))
    put("tracks_json", "readsb-trace-head.json", json.dumps(readsb if not isinstance(readsb, dict) else
                                                            {k: (v[:10] if isinstance(v, list) else v)
                                                             for k, v in readsb.items()}))


def vtk_seeds():
    points = [(0, 0, 0), (1.5, 0, 0), (1.5, 2, 0), (-1, -1, 3), (4, 5, 6.25)]
    header = "# vtk DataFile Version 4.2\nstreamlines\n%s\nDATASET POLYDATA\n"
    ascii_points = "POINTS 5 float\n" + "".join("%g %g %g\n" % p for p in points)
    put("vtk_polydata", "count-prefixed-ascii.vtk", header % "ASCII" + ascii_points + "LINES 3 9\n3 0 1 2\n2 3 4\n1 4\n")
    binary_points = ("POINTS 5 float\n").encode() + b"".join(struct.pack(">3f", *p) for p in points) + b"\n"
    put("vtk_polydata", "count-prefixed-binary.vtk",
        (header % "BINARY").encode() + binary_points + b"LINES 3 9\n" +
        struct.pack(">9i", 3, 0, 1, 2, 2, 3, 4, 1, 4) + b"\nPOINT_DATA 5\nSCALARS s float 1\n")
    put("vtk_polydata", "offsets-ascii.vtk", header % "ASCII" + ascii_points +
        "LINES 4 6\nOFFSETS vtktypeint64\n0 3 5 6\nCONNECTIVITY vtktypeint64\n0 1 2 3 4 4\n")
    put("vtk_polydata", "offsets-binary.vtk",
        (header % "BINARY").encode() + binary_points + b"LINES 4 6\nOFFSETS vtktypeint64\n" +
        struct.pack(">4q", 0, 3, 5, 6) + b"\nCONNECTIVITY vtktypeint64\n" + struct.pack(">6q", 0, 1, 2, 3, 4, 4))


# ---- Protocol ----

def protocol_blocks():
    """The JSON examples of PROTOCOL.md, with the section each is in."""
    text = open(os.path.join(ROOT, "protocol", "PROTOCOL.md"), encoding="utf-8").read()
    section = ""
    blocks = []
    lines = text.split("\n")
    i = 0
    while i < len(lines):
        if lines[i].startswith("## "):
            section = lines[i]
        if lines[i].startswith("```json"):
            body = []
            i += 1
            while not lines[i].startswith("```"):
                body.append(lines[i])
                i += 1
            blocks.append((section, lines[i - len(body) - 1], "\n".join(body)))
        i += 1
    return blocks


def protocol_seeds():
    blocks = protocol_blocks()
    views = [b for s, info, b in blocks if "View description" in s and "invalid" not in info]
    for n, body in enumerate(views):
        put("view_json", "protocol-md-%02d.json" % n, body)
    for n, (_, _, body) in enumerate(blocks):
        put("json_guard", "protocol-md-%02d.json" % n, body)
    for name in sorted(os.listdir(os.path.join(ROOT, "examples"))):
        if name.endswith(".json"):
            with open(os.path.join(ROOT, "examples", name), "rb") as f:
                put("view_json", "example-" + name, f.read())
    commands = []
    for s, info, body in blocks:
        if "WebSocket" in s:
            for piece in re.split(r"\n(?=\{)", body):
                try:
                    value = json.loads(piece)
                except ValueError:
                    continue
                if isinstance(value, dict) and "type" in value and "id" in value and value["type"] not in (
                        "hello", "state", "picked", "error", "stats"):
                    commands.append(piece)
    for n, piece in enumerate(commands):
        put("session_command", "protocol-md-%02d.json" % n, piece)
    # REST bodies: one byte choosing the request kind (0 render, 1 pick, 2 volume load), then the body.
    with open(os.path.join(ROOT, "examples", "demo-lens.json"), "rb") as f:
        view = json.loads(f.read())
    render = dict(view, volume="demo-bag", format="png", quality=90)
    pick = dict(view, volume="demo-bag", px=[475, 319])
    put("rest_messages", "render.json", b"\x00" + json.dumps(render).encode())
    put("rest_messages", "pick.json", b"\x01" + json.dumps(pick).encode())
    put("rest_messages", "load.json", b"\x02" + b'{"path": "ct/tooth.nrrd", "id": "tooth"}')
    put("rest_messages", "load-no-id.json", b"\x02" + b'{"path": "lung"}')
    put("json_guard", "deep.json", "[" * 8 + "]" * 8)
    put("json_guard", "repeated-key.json", '{"a": 1, "b": {"c": [1, 2, {"d": "\\u00e9"}]}, "a": 2}')
    put("json_guard", "utf8-long.json", json.dumps({"name": "\u00e9\u4e2d\U0001F600" * 30}, ensure_ascii=False))

    # Frame headers: encoded as the server writes them (PROTOCOL.md 5.3), with a small payload.
    def frame(flags, frame_id, command_id, image, view_size, render_ms, encode_ms, quality, payload):
        return (struct.pack("<IHHQQHHHHffHHI", 0x31465655, 48, flags, frame_id, command_id, image[0], image[1],
                            view_size[0], view_size[1], render_ms, encode_ms, quality, 0, len(payload)) + payload)
    put("frame_header", "interactive.bin", frame(1, 7, 3, (400, 300), (800, 600), 12.5, 1.5, 50, b"\xff\xd8\xff\xd9"))
    put("frame_header", "still-lens.bin", frame(2 | 8, 8, 3, (800, 600), (800, 600), 40.0, 4.0, 92, b"\xff\xd8" * 8))
    put("frame_header", "longer-header.bin",
        frame(4, 9, 4, (16, 16), (16, 16), 1.0, 1.0, 85, b"").replace(struct.pack("<H", 48), struct.pack("<H", 52), 1)
        [:-4] + struct.pack("<I", 0) + b"\0\0\0\0")


def main():
    nrrd_seeds()
    metaimage_seeds()
    vti_seeds()
    nifti_seeds()
    raw_seeds()
    dicom_seeds()
    tracks_seeds()
    vtk_seeds()
    protocol_seeds()


if __name__ == "__main__":
    main()
