// Material calibrations: piecewise-linear maps from reference CT numbers to a bag's values, and where they come from.
#include "render/tip/material_calibration.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <sstream>

#include "render/demo/bag_painter.h"
#include "render/pack/bag_packer.h"
#include "render/pack/pack_spec.h"

namespace unveil {

namespace {

float referenceHu(Material m) { return materialInfo(m).referenceHu; }

std::string trimmed(std::string_view s) {
  const auto begin = s.find_first_not_of(" \t");
  if (begin == std::string_view::npos) return {};
  const auto end = s.find_last_not_of(" \t");
  return std::string(s.substr(begin, end - begin + 1));
}

std::optional<double> parseNumber(const std::string& text) {
  double v = 0.0;
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
  if (ec != std::errc() || end != text.data() + text.size() || !std::isfinite(v)) return std::nullopt;
  return v;
}

// "name=value" entries separated by `separators`, in order.
std::vector<std::pair<std::string, std::string>> splitEntries(std::string_view text, std::string_view separators) {
  std::vector<std::pair<std::string, std::string>> entries;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find_first_of(separators, start), text.size());
    const std::string entry = trimmed(text.substr(start, end - start));
    if (!entry.empty()) {
      const std::size_t eq = entry.find('=');
      if (eq == std::string::npos) {
        entries.emplace_back(entry, std::string());
      } else {
        entries.emplace_back(trimmed(std::string_view(entry).substr(0, eq)), trimmed(std::string_view(entry).substr(eq + 1)));
      }
    }
    start = end + 1;
  }
  return entries;
}

std::string number(double v) {
  std::ostringstream out;
  out << v;
  return out.str();
}

}  // namespace

MaterialScale parseMaterialScale(std::string_view text) {
  if (text.size() > MaterialScale::kMaxTextBytes) {
    throw TipError("--material-scale is longer than " + std::to_string(MaterialScale::kMaxTextBytes) + " characters");
  }
  MaterialScale scale;
  bool seen[kMaterialCount] = {};
  for (const auto& [name, valueText] : splitEntries(text, ",;")) {
    const auto material = materialByName(name);
    if (!material) {
      std::string known;
      for (const MaterialInfo& info : materialTable()) known += (known.empty() ? "" : ", ") + std::string(info.name);
      throw TipError("--material-scale: unknown material '" + name + "' (known: " + known + ")");
    }
    const auto value = parseNumber(valueText);
    if (!value) throw TipError("--material-scale: '" + name + "=" + valueText + "' needs a finite number after '='");
    if (seen[static_cast<int>(*material)]) throw TipError("--material-scale: '" + name + "' is given twice");
    seen[static_cast<int>(*material)] = true;
    scale.anchors.push_back({*material, static_cast<float>(*value)});
  }
  if (!seen[static_cast<int>(Material::kAir)]) throw TipError("--material-scale: the value of air is missing (air=...)");
  if (scale.anchors.size() < MaterialScale::kMinAnchors) {
    throw TipError("--material-scale: give air and at least " + std::to_string(MaterialScale::kMinAnchors - 1) +
                   " more materials, e.g. air=0,organic=...,water=...,aluminium=...,steel=...");
  }
  auto sorted = scale.anchors;
  std::sort(sorted.begin(), sorted.end(),
            [](const MaterialAnchor& a, const MaterialAnchor& b) { return referenceHu(a.material) < referenceHu(b.material); });
  for (std::size_t i = 1; i < sorted.size(); ++i) {
    if (!(sorted[i].value > sorted[i - 1].value)) {
      throw TipError(std::string("--material-scale: ") + materialName(sorted[i].material) + "=" + number(sorted[i].value) +
                     " must be above " + materialName(sorted[i - 1].material) + "=" + number(sorted[i - 1].value) +
                     " (denser materials have higher values)");
    }
  }
  return scale;
}

MaterialCalibration::MaterialCalibration(std::string source, std::vector<MaterialAnchor> anchors, float floorValue,
                                         float ceilingValue)
    : source_(std::move(source)), anchors_(std::move(anchors)), floor_(floorValue), ceiling_(ceilingValue) {
  if (anchors_.size() < 2) throw TipError("a material calibration needs at least two anchors");
  if (!(ceiling_ > floor_)) throw TipError("a material calibration needs a value range with ceiling above floor");
  auto sorted = anchors_;
  std::sort(sorted.begin(), sorted.end(),
            [](const MaterialAnchor& a, const MaterialAnchor& b) { return referenceHu(a.material) < referenceHu(b.material); });
  for (const MaterialInfo& info : materialTable()) {
    const float hu = info.referenceHu;
    float v = 0.f;
    const MaterialAnchor* exact = nullptr;
    for (const auto& a : sorted) {
      if (a.material == info.material) exact = &a;
    }
    if (exact) {
      v = exact->value;
    } else {
      // The segment that brackets hu, or the first or last one extended.
      std::size_t i = 1;
      while (i + 1 < sorted.size() && referenceHu(sorted[i].material) < hu) ++i;
      const MaterialAnchor& a = sorted[i - 1];
      const MaterialAnchor& b = sorted[i];
      const float ha = referenceHu(a.material), hb = referenceHu(b.material);
      v = a.value + (b.value - a.value) * (hu - ha) / (hb - ha);
    }
    values_[static_cast<std::size_t>(info.material)] = std::clamp(v, floor_, ceiling_);
  }
}

float MaterialCalibration::occupiedThreshold() const {
  return 0.5f * (value(Material::kAir) + value(Material::kFabric));
}

float MaterialCalibration::solidThreshold() const {
  return 0.5f * (value(Material::kFabric) + std::min(value(Material::kPaper), value(Material::kLiquid)));
}

float MaterialCalibration::opaqueThreshold() const {
  return 0.5f * (value(Material::kPlastic) + value(Material::kGlass));
}

float MaterialCalibration::sameDensityTolerance() const {
  return kSameDensityShare * std::fabs(value(Material::kSteel) - value(Material::kAir));
}

MaterialCalibration hounsfieldCalibration(std::string source, float floorHu, float ceilingHu) {
  std::vector<MaterialAnchor> anchors;
  for (const MaterialInfo& info : materialTable()) anchors.push_back({info.material, info.referenceHu});
  return MaterialCalibration(std::move(source), std::move(anchors), floorHu, ceilingHu);
}

MaterialCalibration packScaleCalibration(std::string source, float scale,
                                         const std::vector<std::pair<std::string, float>>& namedDensities) {
  std::vector<MaterialAnchor> anchors{{Material::kAir, 0.f}};
  for (const auto& [name, density] : namedDensities) {
    const auto material = materialByName(name);
    if (!material) throw TipError("the packer's material '" + name + "' has no counterpart in the material table");
    if (*material == Material::kAir) continue;
    anchors.push_back({*material, density * scale});
  }
  return MaterialCalibration(std::move(source), std::move(anchors), 0.f, scale);
}

namespace {

// "scale=60000; air=0; fabric=0.18; ...": the packer's own record of its scale.
std::optional<MaterialCalibration> fromPackRecord(const std::string& record, std::string* whyNot) {
  std::optional<double> scale;
  std::vector<std::pair<std::string, float>> named;
  for (const auto& [key, valueText] : splitEntries(record, ";")) {
    const auto value = parseNumber(valueText);
    if (!value) {
      if (whyNot) *whyNot = std::string(kPackMaterialsKey) + " has a malformed entry '" + key + "=" + valueText + "'";
      return std::nullopt;
    }
    if (key == "scale") {
      scale = *value;
    } else if (key != "air") {
      if (!materialByName(key)) {
        if (whyNot) *whyNot = std::string(kPackMaterialsKey) + " names an unknown material '" + key + "'";
        return std::nullopt;
      }
      named.emplace_back(key, static_cast<float>(*value));
    }
  }
  if (!scale || !(*scale > 0.0) || named.empty()) {
    if (whyNot) *whyNot = std::string(kPackMaterialsKey) + " lacks a positive scale or named materials";
    return std::nullopt;
  }
  return packScaleCalibration("packed bag (" + std::string(kPackMaterialsKey) + ")", static_cast<float>(*scale), named);
}

std::optional<double> metadataNumber(const Volume& volume, std::string_view key) {
  const std::string* text = volume.provenance.metadataValue(key);
  if (!text) return std::nullopt;
  return parseNumber(*text);
}

}  // namespace

std::optional<MaterialCalibration> calibrationFromProvenance(const Volume& volume, std::string* whyNot) {
  const VolumeProvenance& p = volume.provenance;
  if (const std::string* record = p.metadataValue(kPackMaterialsKey)) return fromPackRecord(*record, whyNot);
  if (p.format == "pack" || p.format == "demo" || p.metadataValue("unveil_pack_description")) {
    return packScaleCalibration(p.format == "demo" ? "demo bag (the packer's named materials)"
                                                   : "packed bag (the packer's named materials)",
                                kBagValueScale, namedMaterials());
  }
  if (p.format == "dicom" || p.format == "dicos") {
    const std::string* modality = p.metadataValue("Modality");
    const std::string* rescaleType = p.metadataValue("RescaleType");
    if (!modality || *modality != "CT") {
      if (whyNot) *whyNot = p.format + " scan of modality '" + (modality ? *modality : std::string("none")) +
                            "': only CT is in Hounsfield units";
      return std::nullopt;
    }
    if (rescaleType && *rescaleType != "HU") {
      if (whyNot) *whyNot = p.format + " CT whose RescaleType is '" + *rescaleType + "', not HU";
      return std::nullopt;
    }
    const auto bits = metadataNumber(volume, "BitsStored");
    const auto signedPixels = metadataNumber(volume, "PixelRepresentation");
    const double slope = metadataNumber(volume, "RescaleSlope").value_or(1.0);
    const double intercept = metadataNumber(volume, "RescaleIntercept").value_or(0.0);
    if (!bits || *bits < 1 || *bits > 32 || !(slope != 0.0)) {
      if (whyNot) *whyNot = p.format + " CT without BitsStored or with a zero RescaleSlope: its value range is unknown";
      return std::nullopt;
    }
    const bool isSigned = signedPixels && *signedPixels == 1.0;
    const double top = isSigned ? std::ldexp(1.0, static_cast<int>(*bits) - 1) - 1.0 : std::ldexp(1.0, static_cast<int>(*bits)) - 1.0;
    const double bottom = isSigned ? -std::ldexp(1.0, static_cast<int>(*bits) - 1) : 0.0;
    double lo = slope * bottom + intercept, hi = slope * top + intercept;
    if (lo > hi) std::swap(lo, hi);
    return hounsfieldCalibration(p.format + " CT in Hounsfield units (stored range " + number(lo) + " to " + number(hi) + ")",
                                 static_cast<float>(lo), static_cast<float>(hi));
  }
  if (whyNot) {
    *whyNot = "a " + (p.format.empty() ? std::string("volume") : p.format + " volume") +
              " carries no value scale (neither a packed bag's record nor a CT's Hounsfield units)";
  }
  return std::nullopt;
}

MaterialCalibration calibrationFor(const Volume& volume, const std::optional<MaterialScale>& profile) {
  if (profile) {
    float lo = -std::numeric_limits<float>::max(), hi = std::numeric_limits<float>::max();
    if (volume.type() == VoxelType::kUint8) lo = 0.f, hi = 255.f;
    if (volume.type() == VoxelType::kUint16) lo = 0.f, hi = 65535.f;
    for (const auto& a : profile->anchors) {
      if (a.value < lo || a.value > hi) {
        throw TipError(std::string("--material-scale: ") + materialName(a.material) + "=" + number(a.value) +
                       " is outside what a " + voxelTypeName(volume.type()) + " volume can hold");
      }
    }
    return MaterialCalibration(std::string(kMaterialScaleSource), profile->anchors, lo, hi);
  }
  std::string whyNot;
  if (auto calibration = calibrationFromProvenance(volume, &whyNot)) return *calibration;
  throw TipError("threat image projection refuses '" + volume.name + "': " + whyNot +
                 ", so the threat's materials have no known values in it; give a profile with --material-scale "
                 "air=...,organic=...,water=...,aluminium=...,steel=...");
}

}  // namespace unveil
