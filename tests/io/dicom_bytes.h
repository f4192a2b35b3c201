// Writes DICOM Part 10 files byte by byte, the way DICOM libraries other than GDCM lay them out (pydicom, dcmtk):
// a preamble, a meta group with its group length, then the data set in explicit VR little endian, elements in
// ascending tag order, sequences and items of defined length. The tests read these with the loaders, so that the
// loaders are not only checked against files GDCM wrote itself.
#pragma once

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace unveil::test {

// One data set: elements kept by tag, so that they come out in ascending order whatever order they were put in.
class DicomBytes {
 public:
  using Tag = std::pair<std::uint16_t, std::uint16_t>;

  DicomBytes& text(std::uint16_t group, std::uint16_t element, const char* vr, std::string value) {
    // UI values pad with a NUL, every other text VR with a space.
    if (value.size() % 2 != 0) value.push_back(std::string(vr) == "UI" ? '\0' : ' ');
    return raw(group, element, vr, value);
  }
  DicomBytes& us(std::uint16_t group, std::uint16_t element, std::uint16_t v) {
    return raw(group, element, "US", std::string{static_cast<char>(v & 0xff), static_cast<char>(v >> 8)});
  }
  DicomBytes& ul(std::uint16_t group, std::uint16_t element, std::uint32_t v) {
    std::string b(4, '\0');
    for (int i = 0; i < 4; ++i) b[static_cast<std::size_t>(i)] = static_cast<char>((v >> (8 * i)) & 0xff);
    return raw(group, element, "UL", b);
  }
  DicomBytes& fl(std::uint16_t group, std::uint16_t element, const std::vector<float>& v) {
    std::string b(v.size() * 4, '\0');
    std::memcpy(b.data(), v.data(), b.size());  // the test host is little-endian, as the file is
    return raw(group, element, "FL", b);
  }
  DicomBytes& ow(std::uint16_t group, std::uint16_t element, const std::vector<std::uint16_t>& v) {
    std::string b(v.size() * 2, '\0');
    std::memcpy(b.data(), v.data(), b.size());
    return raw(group, element, "OW", b);
  }
  // A sequence of defined length, each item of defined length.
  DicomBytes& sequence(std::uint16_t group, std::uint16_t element, const std::vector<DicomBytes>& items) {
    std::string body;
    for (const DicomBytes& item : items) {
      const std::string content = item.encoded();
      body += tagBytes(0xfffe, 0xe000) + le32(static_cast<std::uint32_t>(content.size())) + content;
    }
    return raw(group, element, "SQ", body);
  }
  DicomBytes& raw(std::uint16_t group, std::uint16_t element, const char* vr, std::string value) {
    elements_[{group, element}] = {vr, std::move(value)};
    return *this;
  }

  // The elements, explicit VR little endian.
  std::string encoded() const {
    std::string out;
    for (const auto& [tag, e] : elements_) {
      const std::string& vr = e.first;
      out += tagBytes(tag.first, tag.second) + vr;
      if (vr == "OB" || vr == "OW" || vr == "SQ" || vr == "UN" || vr == "UT" || vr == "OF") {
        out += std::string(2, '\0') + le32(static_cast<std::uint32_t>(e.second.size()));
      } else {
        if (e.second.size() > 0xffff) throw std::length_error("value too long for a 16-bit length");
        out += le16(static_cast<std::uint16_t>(e.second.size()));
      }
      out += e.second;
    }
    return out;
  }

  // A Part 10 file of this data set: its SOP class and instance (0008,0016), (0008,0018) go into the meta group.
  std::string part10() const {
    DicomBytes meta;
    meta.raw(0x0002, 0x0001, "OB", std::string("\0\1", 2));
    meta.text(0x0002, 0x0002, "UI", value(0x0008, 0x0016));
    meta.text(0x0002, 0x0003, "UI", value(0x0008, 0x0018));
    meta.text(0x0002, 0x0010, "UI", "1.2.840.10008.1.2.1");
    meta.text(0x0002, 0x0012, "UI", "1.2.826.0.1.3680043.10.1001.77");
    meta.text(0x0002, 0x0013, "SH", "OTHER_LIB_1");
    const std::string metaBody = meta.encoded();
    DicomBytes length;
    length.ul(0x0002, 0x0000, static_cast<std::uint32_t>(metaBody.size()));
    return std::string(128, '\0') + "DICM" + length.encoded() + metaBody + encoded();
  }

  void write(const std::filesystem::path& path) const {
    std::ofstream out(path, std::ios::binary);
    const std::string bytes = part10();
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) throw std::runtime_error("cannot write " + path.string());
  }

 private:
  std::string value(std::uint16_t group, std::uint16_t element) const {
    const auto it = elements_.find({group, element});
    if (it == elements_.end()) throw std::logic_error("the data set needs its SOP class and instance");
    std::string v = it->second.second;
    while (!v.empty() && v.back() == '\0') v.pop_back();
    return v;
  }
  static std::string le16(std::uint16_t v) { return {static_cast<char>(v & 0xff), static_cast<char>(v >> 8)}; }
  static std::string le32(std::uint32_t v) { return le16(static_cast<std::uint16_t>(v & 0xffff)) + le16(static_cast<std::uint16_t>(v >> 16)); }
  static std::string tagBytes(std::uint16_t group, std::uint16_t element) { return le16(group) + le16(element); }

  std::map<Tag, std::pair<std::string, std::string>> elements_;
};

// A multi-frame DICOS CT as another library writes it: uint16 frames of `columns` x `rows`, per-frame Plane
// Position and Frame Content, shared Pixel Measures, Plane Orientation and Pixel Value Transformation (HU).
struct OtherLibraryCt {
  std::string sopClass = "1.2.840.10008.5.1.4.1.1.501.1";  // DICOS CT; DICOM Enhanced CT is ...1.1.2.1
  std::string sopInstance = "1.2.826.0.1.3680043.10.1001.61";
  std::string study = "1.2.826.0.1.3680043.10.1001.62";
  int columns = 8, rows = 6, frames = 5;
  double spacingX = 0.7, spacingY = 0.9, sliceMm = 1.5;
  double intercept = -1024;
  bool descending = true;  // frames stored from the top down
  int value(int x, int y, int frame) const { return 1024 + x + 10 * y + 100 * frame; }
};

inline DicomBytes otherLibraryCt(const OtherLibraryCt& ct) {
  DicomBytes ds;
  ds.text(0x0008, 0x0016, "UI", ct.sopClass);
  ds.text(0x0008, 0x0018, "UI", ct.sopInstance);
  ds.text(0x0008, 0x0060, "CS", "CT");
  ds.text(0x0008, 0x0070, "LO", "Other Scanner Co");
  ds.text(0x0020, 0x000d, "UI", ct.study);
  ds.text(0x0020, 0x000e, "UI", ct.study + ".1");
  ds.text(0x0020, 0x0013, "IS", "1");
  ds.text(0x0020, 0x0052, "UI", ct.study + ".2");
  ds.us(0x0028, 0x0002, 1);
  ds.text(0x0028, 0x0004, "CS", "MONOCHROME2");
  ds.text(0x0028, 0x0008, "IS", std::to_string(ct.frames));
  ds.us(0x0028, 0x0010, static_cast<std::uint16_t>(ct.rows));
  ds.us(0x0028, 0x0011, static_cast<std::uint16_t>(ct.columns));
  ds.us(0x0028, 0x0100, 16);
  ds.us(0x0028, 0x0101, 12);
  ds.us(0x0028, 0x0102, 11);
  ds.us(0x0028, 0x0103, 0);
  auto number = [](double v) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", v);
    return std::string(text);
  };
  DicomBytes measures, orientation, transform, shared;
  measures.text(0x0028, 0x0030, "DS", number(ct.spacingY) + "\\" + number(ct.spacingX));
  measures.text(0x0018, 0x0050, "DS", number(ct.sliceMm));
  orientation.text(0x0020, 0x0037, "DS", "1\\0\\0\\0\\1\\0");
  transform.text(0x0028, 0x1052, "DS", number(ct.intercept));
  transform.text(0x0028, 0x1053, "DS", "1");
  transform.text(0x0028, 0x1054, "LO", "HU");
  shared.sequence(0x0028, 0x9110, {measures});
  shared.sequence(0x0020, 0x9116, {orientation});
  shared.sequence(0x0028, 0x9145, {transform});
  ds.sequence(0x5200, 0x9229, {shared});
  std::vector<DicomBytes> perFrame;
  for (int f = 0; f < ct.frames; ++f) {
    const int slice = ct.descending ? ct.frames - 1 - f : f;
    DicomBytes content, position, group;
    content.ul(0x0020, 0x9157, static_cast<std::uint32_t>(f + 1));  // Dimension Index Values
    position.text(0x0020, 0x0032, "DS", "-10\\-20\\" + number(100 + slice * ct.sliceMm));
    group.sequence(0x0020, 0x9111, {content});
    group.sequence(0x0020, 0x9113, {position});
    perFrame.push_back(group);
  }
  ds.sequence(0x5200, 0x9230, perFrame);
  std::vector<std::uint16_t> pixels;
  for (int f = 0; f < ct.frames; ++f)
    for (int y = 0; y < ct.rows; ++y)
      for (int x = 0; x < ct.columns; ++x) pixels.push_back(static_cast<std::uint16_t>(ct.value(x, y, f)));
  ds.ow(0x7fe0, 0x0010, pixels);
  return ds;
}

// A machine report of the same layout: one threat per box, voxel base and extents in the stored frame order.
struct OtherLibraryThreat {
  std::uint16_t id = 1;
  std::vector<float> base{1, 1, 1}, extents{3, 2, 2};
  std::string category = "EXPLOSIVE", description = "sheet explosive";
  float probability = 0.9f;
};

inline DicomBytes otherLibraryReport(const OtherLibraryCt& ct, const std::vector<OtherLibraryThreat>& threats,
                                     const std::string& instance = "1.2.826.0.1.3680043.10.1001.69",
                                     bool referenceScan = true) {
  DicomBytes ds;
  ds.text(0x0008, 0x0016, "UI", "1.2.840.10008.5.1.4.1.1.501.3");
  ds.text(0x0008, 0x0018, "UI", instance);
  ds.text(0x0008, 0x0060, "CS", "TDR");
  ds.text(0x0020, 0x000d, "UI", ct.study);
  ds.text(0x4010, 0x1027, "CS", "MACHINE");
  ds.text(0x4010, 0x1029, "LO", "other-atr 2.1");
  ds.text(0x4010, 0x1031, "CS", threats.empty() ? "CLEAR" : "ALARM");
  std::vector<DicomBytes> items;
  for (const OtherLibraryThreat& t : threats) {
    DicomBytes item, representation, ref, roi, assessment;
    item.us(0x4010, 0x1010, t.id);
    if (referenceScan) {
      ref.text(0x0008, 0x1150, "UI", "1.2.840.10008.5.1.4.1.1.501.1");
      ref.text(0x0008, 0x1155, "UI", ct.sopInstance);
      representation.sequence(0x0008, 0x114a, {ref});
    }
    roi.fl(0x4010, 0x1004, t.base);
    roi.fl(0x4010, 0x1005, t.extents);
    representation.sequence(0x4010, 0x1001, {roi});
    item.sequence(0x4010, 0x1037, {representation});
    assessment.text(0x4010, 0x1012, "CS", t.category);
    assessment.text(0x4010, 0x1013, "LT", t.description);
    assessment.text(0x4010, 0x1014, "CS", "NO_INTERFERENCE");
    assessment.text(0x4010, 0x1015, "CS", "THREAT");
    assessment.fl(0x4010, 0x1016, {t.probability});
    item.sequence(0x4010, 0x1038, {assessment});
    items.push_back(item);
  }
  if (!items.empty()) ds.sequence(0x4010, 0x1011, items);
  return ds;
}

}  // namespace unveil::test
