// DICOS files for the browser tests, written byte by byte as a DICOM library other than GDCM lays them out: a Part 10
// preamble and meta group with its length, explicit VR little endian, elements in ascending tag order, sequences
// and items of defined length. A multi-frame CT (per-frame Plane Position, shared Pixel Measures, Plane Orientation
// and Pixel Value Transformation in Hounsfield units) and a machine Threat Detection Report of boxes in its voxels.

const LONG_VRS = new Set(["OB", "OW", "SQ", "UN", "UT", "OF"]);

function tagBytes(group, element) {
  const b = Buffer.alloc(4);
  b.writeUInt16LE(group, 0);
  b.writeUInt16LE(element, 2);
  return b;
}

class DataSet {
  constructor() {
    this.elements = new Map(); // "gggg,eeee" -> { group, element, vr, value: Buffer }
  }
  raw(group, element, vr, value) {
    this.elements.set(`${group.toString(16).padStart(4, "0")},${element.toString(16).padStart(4, "0")}`, { group, element, vr, value });
    return this;
  }
  text(group, element, vr, text) {
    let value = Buffer.from(text, "latin1");
    if (value.length % 2) value = Buffer.concat([value, Buffer.from(vr === "UI" ? "\0" : " ")]);
    return this.raw(group, element, vr, value);
  }
  us(group, element, v) {
    const b = Buffer.alloc(2);
    b.writeUInt16LE(v);
    return this.raw(group, element, "US", b);
  }
  ul(group, element, v) {
    const b = Buffer.alloc(4);
    b.writeUInt32LE(v);
    return this.raw(group, element, "UL", b);
  }
  fl(group, element, values) {
    const b = Buffer.alloc(4 * values.length);
    values.forEach((v, i) => b.writeFloatLE(v, 4 * i));
    return this.raw(group, element, "FL", b);
  }
  sequence(group, element, items) {
    const parts = [];
    for (const item of items) {
      const content = item.encode();
      const header = Buffer.alloc(8);
      header.writeUInt16LE(0xfffe, 0);
      header.writeUInt16LE(0xe000, 2);
      header.writeUInt32LE(content.length, 4);
      parts.push(header, content);
    }
    return this.raw(group, element, "SQ", Buffer.concat(parts));
  }
  encode() {
    const keys = [...this.elements.keys()].sort();
    const parts = [];
    for (const key of keys) {
      const { group, element, vr, value } = this.elements.get(key);
      parts.push(tagBytes(group, element), Buffer.from(vr, "latin1"));
      if (LONG_VRS.has(vr)) {
        const length = Buffer.alloc(6);
        length.writeUInt32LE(value.length, 2);
        parts.push(length);
      } else {
        const length = Buffer.alloc(2);
        length.writeUInt16LE(value.length);
        parts.push(length);
      }
      parts.push(value);
    }
    return Buffer.concat(parts);
  }
  value(group, element) {
    const key = `${group.toString(16).padStart(4, "0")},${element.toString(16).padStart(4, "0")}`;
    return this.elements.get(key).value.toString("latin1").replace(/\0+$/, "");
  }
  part10() {
    const meta = new DataSet()
      .raw(0x0002, 0x0001, "OB", Buffer.from([0, 1]))
      .text(0x0002, 0x0002, "UI", this.value(0x0008, 0x0016))
      .text(0x0002, 0x0003, "UI", this.value(0x0008, 0x0018))
      .text(0x0002, 0x0010, "UI", "1.2.840.10008.1.2.1")
      .text(0x0002, 0x0012, "UI", "1.2.826.0.1.3680043.10.1001.77")
      .text(0x0002, 0x0013, "SH", "OTHER_LIB_1");
    const body = meta.encode();
    const length = new DataSet().ul(0x0002, 0x0000, body.length).encode();
    return Buffer.concat([Buffer.alloc(128), Buffer.from("DICM"), length, body, this.encode()]);
  }
}

export const STUDY_UID = "1.2.826.0.1.3680043.10.1001.162";
export const CT_UID = "1.2.826.0.1.3680043.10.1001.161";
export const REPORT_UID = "1.2.826.0.1.3680043.10.1001.169";

// A suitcase-sized CT of `n`^2 x `frames` voxels of `spacingMm` in HU: air, a plastic shell, and a dense block
// (2000 HU) at voxels `block` ([x0, y0, z0, x1, y1, z1], in position order, z ascending).
export function dicosCt({ n = 48, frames = 32, spacingMm = 4, block = [18, 18, 12, 30, 30, 20] } = {}) {
  const ds = new DataSet()
    .text(0x0008, 0x0016, "UI", "1.2.840.10008.5.1.4.1.1.501.1")
    .text(0x0008, 0x0018, "UI", CT_UID)
    .text(0x0008, 0x0060, "CS", "CT")
    .text(0x0020, 0x000d, "UI", STUDY_UID)
    .text(0x0020, 0x000e, "UI", `${STUDY_UID}.1`)
    .text(0x0020, 0x0052, "UI", `${STUDY_UID}.2`)
    .us(0x0028, 0x0002, 1)
    .text(0x0028, 0x0004, "CS", "MONOCHROME2")
    .text(0x0028, 0x0008, "IS", String(frames))
    .us(0x0028, 0x0010, n)
    .us(0x0028, 0x0011, n)
    .us(0x0028, 0x0100, 16)
    .us(0x0028, 0x0101, 12)
    .us(0x0028, 0x0102, 11)
    .us(0x0028, 0x0103, 0);
  const measures = new DataSet().text(0x0028, 0x0030, "DS", `${spacingMm}\\${spacingMm}`).text(0x0018, 0x0050, "DS", String(spacingMm));
  const orientation = new DataSet().text(0x0020, 0x0037, "DS", "1\\0\\0\\0\\1\\0");
  const transform = new DataSet().text(0x0028, 0x1052, "DS", "-1024").text(0x0028, 0x1053, "DS", "1").text(0x0028, 0x1054, "LO", "HU");
  const shared = new DataSet().sequence(0x0028, 0x9110, [measures]).sequence(0x0020, 0x9116, [orientation])
    .sequence(0x0028, 0x9145, [transform]);
  ds.sequence(0x5200, 0x9229, [shared]);
  const perFrame = [];
  for (let f = 0; f < frames; f++) {
    const content = new DataSet().ul(0x0020, 0x9157, f + 1);
    const position = new DataSet().text(0x0020, 0x0032, "DS", `0\\0\\${f * spacingMm}`);
    perFrame.push(new DataSet().sequence(0x0020, 0x9111, [content]).sequence(0x0020, 0x9113, [position]));
  }
  ds.sequence(0x5200, 0x9230, perFrame);
  const pixels = Buffer.alloc(n * n * frames * 2);
  const [bx0, by0, bz0, bx1, by1, bz1] = block;
  for (let z = 0; z < frames; z++) {
    for (let y = 0; y < n; y++) {
      for (let x = 0; x < n; x++) {
        const shell = x < 2 || y < 2 || z < 2 || x >= n - 2 || y >= n - 2 || z >= frames - 2;
        const inBlock = x >= bx0 && x < bx1 && y >= by0 && y < by1 && z >= bz0 && z < bz1;
        const hu = inBlock ? 2000 : shell ? 100 : -1000;
        pixels.writeUInt16LE(hu + 1024, 2 * ((z * n + y) * n + x));
      }
    }
  }
  ds.raw(0x7fe0, 0x0010, "OW", pixels);
  return ds.part10();
}

// A machine report: one threat per box ({ id, base: [x, y, z], extents: [x, y, z], category, description,
// probability }), voxels of the scan in its stored frame order.
export function machineReport(threats) {
  const ds = new DataSet()
    .text(0x0008, 0x0016, "UI", "1.2.840.10008.5.1.4.1.1.501.3")
    .text(0x0008, 0x0018, "UI", REPORT_UID)
    .text(0x0008, 0x0060, "CS", "TDR")
    .text(0x0020, 0x000d, "UI", STUDY_UID)
    .text(0x4010, 0x1027, "CS", "MACHINE")
    .text(0x4010, 0x1029, "LO", "web-test-atr 1.0")
    .text(0x4010, 0x1031, "CS", "ALARM");
  const items = threats.map((t) => {
    const ref = new DataSet().text(0x0008, 0x1150, "UI", "1.2.840.10008.5.1.4.1.1.501.1").text(0x0008, 0x1155, "UI", CT_UID);
    const roi = new DataSet().fl(0x4010, 0x1004, t.base).fl(0x4010, 0x1005, t.extents);
    const representation = new DataSet().sequence(0x0008, 0x114a, [ref]).sequence(0x4010, 0x1001, [roi]);
    const assessment = new DataSet()
      .text(0x4010, 0x1012, "CS", t.category)
      .text(0x4010, 0x1013, "LT", t.description)
      .text(0x4010, 0x1014, "CS", "NO_INTERFERENCE")
      .text(0x4010, 0x1015, "CS", "THREAT")
      .fl(0x4010, 0x1016, [t.probability]);
    return new DataSet().us(0x4010, 0x1010, t.id).sequence(0x4010, 0x1037, [representation]).sequence(0x4010, 0x1038, [assessment]);
  });
  ds.sequence(0x4010, 0x1011, items);
  return ds.part10();
}

// A multipart/form-data body of files ([name, bytes]) and its Content-Type.
export function multipartBody(files, boundary = "unveil-web-test-boundary") {
  const parts = [];
  for (const [name, bytes] of files) {
    parts.push(Buffer.from(`--${boundary}\r\nContent-Disposition: form-data; name="files"; filename="${name}"\r\n` +
                           "Content-Type: application/dicom\r\n\r\n"), bytes, Buffer.from("\r\n"));
  }
  parts.push(Buffer.from(`--${boundary}--\r\n`));
  return { body: Buffer.concat(parts), contentType: `multipart/form-data; boundary=${boundary}` };
}
