// Builds small DICOS files for the tests with GDCM: CT images (multi-frame with functional groups, or single
// frames) and machine Threat Detection Reports; the attributes written are those tests/io/README.md lists.
#pragma once

#include <gdcmDataSet.h>
#include <gdcmFile.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmTransferSyntax.h>
#include <gdcmWriter.h>

#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <functional>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace unveil::test {

using Position = std::array<double, 3>;

inline gdcm::DataElement textElement(std::uint16_t group, std::uint16_t element, gdcm::VR vr, std::string value) {
  if (value.size() % 2 != 0) value.push_back(vr == gdcm::VR::UI ? '\0' : ' ');
  gdcm::DataElement de(gdcm::Tag(group, element));
  de.SetVR(vr);
  de.SetByteValue(value.data(), static_cast<gdcm::VL::Type>(value.size()));
  return de;
}

inline void putText(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, gdcm::VR vr, const std::string& value) {
  ds.Replace(textElement(group, element, vr, value));
}

inline void putBinary(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, gdcm::VR vr, const void* data,
                      std::size_t bytes) {
  gdcm::DataElement de(gdcm::Tag(group, element));
  de.SetVR(vr);
  de.SetByteValue(static_cast<const char*>(data), static_cast<gdcm::VL::Type>(bytes));
  ds.Replace(de);
}

inline void putUS(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, std::uint16_t v) {
  putBinary(ds, group, element, gdcm::VR::US, &v, 2);  // the test host is little-endian, as the files are
}

inline void putFL(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, const std::vector<float>& v) {
  putBinary(ds, group, element, gdcm::VR::FL, v.data(), v.size() * 4);
}

inline void putSequence(gdcm::DataSet& ds, std::uint16_t group, std::uint16_t element, const std::vector<gdcm::DataSet>& items) {
  gdcm::SmartPointer<gdcm::SequenceOfItems> sq = new gdcm::SequenceOfItems();
  sq->SetLengthToUndefined();
  for (const auto& nested : items) {
    gdcm::Item item;
    item.SetVLToUndefined();
    item.SetNestedDataSet(nested);
    sq->AddItem(item);
  }
  gdcm::DataElement de(gdcm::Tag(group, element));
  de.SetVR(gdcm::VR::SQ);
  de.SetValue(*sq);
  de.SetVLToUndefined();
  ds.Replace(de);
}

inline std::string numbers(const std::vector<double>& values) {
  std::string out;
  for (std::size_t i = 0; i < values.size(); ++i) {
    char text[32];
    std::snprintf(text, sizeof text, "%g", values[i]);
    out += (i ? "\\" : "") + std::string(text);
  }
  return out;
}

inline void writeDataSet(const std::filesystem::path& path, const gdcm::DataSet& ds) {
  gdcm::Writer writer;
  writer.SetFileName(path.string().c_str());
  writer.GetFile().SetDataSet(ds);
  writer.GetFile().GetHeader().SetDataSetTransferSyntax(gdcm::TransferSyntax::ExplicitVRLittleEndian);
  if (!writer.Write()) throw std::runtime_error("cannot write " + path.string());
}

// A DICOS CT image: uint16 (or int16) frames with the geometry in the functional groups, or at the top level.
struct DicosCt {
  std::string sopClass = "1.2.840.10008.5.1.4.1.1.501.1";
  std::string sopInstance = "1.2.826.0.1.3680043.10.1001.1";
  int columns = 6, rows = 5, frames = 4;
  bool isSigned = false;
  std::vector<Position> positions;                 // per frame (empty: none)
  std::optional<double> spacingBetweenSlices;      // in the shared Pixel Measures
  double spacingX = 0.8, spacingY = 0.6;
  std::vector<double> slopes{1.0}, intercepts{-1024.0};  // one value for all frames, or one per frame
  std::string rescaleType = "HU";
  bool functionalGroups = true;                    // false: single-frame style top-level attributes
  std::optional<int> perFrameItems;                // a different number of per-frame items (malformed)
  std::string numberOfFrames;                      // overrides the written NumberOfFrames text
  std::function<int(int x, int y, int frame)> value = [](int x, int y, int f) { return 1000 + x + 10 * y + 100 * f; };
};

inline gdcm::DataSet dicosCtDataSet(const DicosCt& ct) {
  gdcm::DataSet ds;
  putText(ds, 0x0008, 0x0016, gdcm::VR::UI, ct.sopClass);
  putText(ds, 0x0008, 0x0018, gdcm::VR::UI, ct.sopInstance);
  putText(ds, 0x0008, 0x0060, gdcm::VR::CS, "CT");
  putText(ds, 0x0020, 0x000d, gdcm::VR::UI, "1.2.826.0.1.3680043.10.1001.2");
  putText(ds, 0x0020, 0x000e, gdcm::VR::UI, "1.2.826.0.1.3680043.10.1001.3");
  putText(ds, 0x0020, 0x0052, gdcm::VR::UI, "1.2.826.0.1.3680043.10.1001.4");
  putUS(ds, 0x0028, 0x0002, 1);
  putText(ds, 0x0028, 0x0004, gdcm::VR::CS, "MONOCHROME2");
  putUS(ds, 0x0028, 0x0010, static_cast<std::uint16_t>(ct.rows));
  putUS(ds, 0x0028, 0x0011, static_cast<std::uint16_t>(ct.columns));
  putUS(ds, 0x0028, 0x0100, 16);
  putUS(ds, 0x0028, 0x0101, 16);
  putUS(ds, 0x0028, 0x0102, 15);
  putUS(ds, 0x0028, 0x0103, ct.isSigned ? 1 : 0);
  putText(ds, 0x0028, 0x0008, gdcm::VR::IS, ct.numberOfFrames.empty() ? std::to_string(ct.frames) : ct.numberOfFrames);
  auto rescale = [&](gdcm::DataSet& target, int frame) {
    const double slope = ct.slopes[ct.slopes.size() == 1 ? 0 : static_cast<std::size_t>(frame)];
    const double intercept = ct.intercepts[ct.intercepts.size() == 1 ? 0 : static_cast<std::size_t>(frame)];
    putText(target, 0x0028, 0x1052, gdcm::VR::DS, numbers({intercept}));
    putText(target, 0x0028, 0x1053, gdcm::VR::DS, numbers({slope}));
    if (!ct.rescaleType.empty()) putText(target, 0x0028, 0x1054, gdcm::VR::LO, ct.rescaleType);
  };
  if (ct.functionalGroups) {
    gdcm::DataSet measures, orientation, shared;
    putText(measures, 0x0028, 0x0030, gdcm::VR::DS, numbers({ct.spacingY, ct.spacingX}));
    if (ct.spacingBetweenSlices) putText(measures, 0x0018, 0x0088, gdcm::VR::DS, numbers({*ct.spacingBetweenSlices}));
    putSequence(shared, 0x0028, 0x9110, {measures});
    putText(orientation, 0x0020, 0x0037, gdcm::VR::DS, "1\\0\\0\\0\\1\\0");
    putSequence(shared, 0x0020, 0x9116, {orientation});
    const bool perFrameRescale = ct.slopes.size() > 1 || ct.intercepts.size() > 1;
    if (!perFrameRescale) {
      gdcm::DataSet transform;
      rescale(transform, 0);
      putSequence(shared, 0x0028, 0x9145, {transform});
    }
    putSequence(ds, 0x5200, 0x9229, {shared});
    const int items = ct.perFrameItems.value_or(ct.positions.empty() && !perFrameRescale ? 0 : ct.frames);
    if (items > 0) {
      std::vector<gdcm::DataSet> perFrame;
      for (int f = 0; f < items; ++f) {
        gdcm::DataSet group;
        if (!ct.positions.empty()) {
          gdcm::DataSet position;
          const Position& p = ct.positions[static_cast<std::size_t>(f) % ct.positions.size()];
          putText(position, 0x0020, 0x0032, gdcm::VR::DS, numbers({p[0], p[1], p[2]}));
          putSequence(group, 0x0020, 0x9113, {position});
        }
        if (perFrameRescale) {
          gdcm::DataSet transform;
          rescale(transform, f);
          putSequence(group, 0x0028, 0x9145, {transform});
        }
        perFrame.push_back(group);
      }
      putSequence(ds, 0x5200, 0x9230, perFrame);
    }
  } else {
    putText(ds, 0x0028, 0x0030, gdcm::VR::DS, numbers({ct.spacingY, ct.spacingX}));
    putText(ds, 0x0020, 0x0037, gdcm::VR::DS, "1\\0\\0\\0\\1\\0");
    if (!ct.positions.empty()) {
      const Position& p = ct.positions.front();
      putText(ds, 0x0020, 0x0032, gdcm::VR::DS, numbers({p[0], p[1], p[2]}));
    }
    rescale(ds, 0);
  }
  std::vector<std::uint16_t> pixels;
  for (int f = 0; f < ct.frames; ++f)
    for (int y = 0; y < ct.rows; ++y)
      for (int x = 0; x < ct.columns; ++x) pixels.push_back(static_cast<std::uint16_t>(ct.value(x, y, f)));
  putBinary(ds, 0x7fe0, 0x0010, gdcm::VR::OW, pixels.data(), pixels.size() * 2);
  return ds;
}

inline void writeDicosCt(const std::filesystem::path& path, const DicosCt& ct) { writeDataSet(path, dicosCtDataSet(ct)); }

// A machine TDR with one threat per region (voxel base and extents in the scan's stored frame order).
struct MachineThreat {
  std::uint16_t id = 1;
  std::vector<float> base{1, 1, 0}, extents{2, 2, 2};
  std::string category = "EXPLOSIVE", description = "sheet explosive", flag = "THREAT", ability = "NO_INTERFERENCE";
  std::optional<float> probability = 0.8f;
  std::vector<std::uint8_t> bitmap;       // empty: none
  std::vector<float> boundingPolygon;     // written instead of the voxel region when set
};

inline gdcm::DataSet machineReport(const std::string& scanInstance, const std::vector<MachineThreat>& threats,
                                   const std::string& instance = "1.2.826.0.1.3680043.10.1001.9") {
  gdcm::DataSet ds;
  putText(ds, 0x0008, 0x0016, gdcm::VR::UI, "1.2.840.10008.5.1.4.1.1.501.3");
  putText(ds, 0x0008, 0x0018, gdcm::VR::UI, instance);
  putText(ds, 0x0008, 0x0060, gdcm::VR::CS, "TDR");
  putText(ds, 0x4010, 0x1027, gdcm::VR::CS, "MACHINE");
  putText(ds, 0x4010, 0x1031, gdcm::VR::CS, "ALARM");
  putText(ds, 0x4010, 0x1029, gdcm::VR::LO, "test-atr 1.0");
  std::vector<gdcm::DataSet> items;
  for (const MachineThreat& t : threats) {
    gdcm::DataSet item, representation, ref, roi, assessment;
    putUS(item, 0x4010, 0x1010, t.id);
    putText(ref, 0x0008, 0x1150, gdcm::VR::UI, "1.2.840.10008.5.1.4.1.1.501.1");
    putText(ref, 0x0008, 0x1155, gdcm::VR::UI, scanInstance);
    putSequence(representation, 0x0008, 0x114a, {ref});
    if (t.boundingPolygon.empty()) {
      putFL(roi, 0x4010, 0x1004, t.base);
      putFL(roi, 0x4010, 0x1005, t.extents);
      if (!t.bitmap.empty()) putBinary(roi, 0x4010, 0x1006, gdcm::VR::OB, t.bitmap.data(), t.bitmap.size());
      putSequence(representation, 0x4010, 0x1001, {roi});
    } else {
      putFL(representation, 0x4010, 0x101d, t.boundingPolygon);
    }
    putSequence(item, 0x4010, 0x1037, {representation});
    putText(assessment, 0x4010, 0x1012, gdcm::VR::CS, t.category);
    putText(assessment, 0x4010, 0x1013, gdcm::VR::LT, t.description);
    putText(assessment, 0x4010, 0x1015, gdcm::VR::CS, t.flag);
    putText(assessment, 0x4010, 0x1014, gdcm::VR::CS, t.ability);
    if (t.probability) putFL(assessment, 0x4010, 0x1016, {*t.probability});
    putSequence(item, 0x4010, 0x1038, {assessment});
    items.push_back(item);
  }
  if (!items.empty()) putSequence(ds, 0x4010, 0x1011, items);
  return ds;
}

}  // namespace unveil::test
