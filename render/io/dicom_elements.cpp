// Bounded DICOM attribute access for the DICOS code (see dicom_elements.h).
#include "render/io/dicom_elements.h"

#include <gdcmByteValue.h>
#include <gdcmDataElement.h>
#include <gdcmItem.h>

#include <charconv>
#include <cmath>
#include <cstring>

namespace unveil::detail {

namespace {

const gdcm::ByteValue* bytesOf(const gdcm::DataSet& ds, const gdcm::Tag& tag) {
  if (!ds.FindDataElement(tag)) return nullptr;
  return ds.GetDataElement(tag).GetByteValue();
}

std::string trimPadding(std::string text) {
  while (!text.empty() && (text.back() == ' ' || text.back() == '\0')) text.pop_back();
  const std::size_t start = text.find_first_not_of(' ');
  return start == std::string::npos ? std::string() : text.substr(start);
}

}  // namespace

std::optional<std::string> dicomText(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxBytes) {
  const gdcm::ByteValue* value = bytesOf(ds, tag);
  if (!value || !value->GetPointer()) return std::nullopt;
  const std::size_t length = std::min<std::size_t>(value->GetLength(), maxBytes);
  return trimPadding(std::string(value->GetPointer(), length));
}

std::vector<std::string> dicomTexts(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxBytes, std::size_t maxCount) {
  std::vector<std::string> out;
  const auto text = dicomText(ds, tag, maxBytes);
  if (!text) return out;
  std::size_t start = 0;
  while (start <= text->size() && out.size() < maxCount) {
    const std::size_t end = std::min(text->find('\\', start), text->size());
    out.push_back(trimPadding(text->substr(start, end - start)));
    start = end + 1;
  }
  return out;
}

std::optional<std::vector<double>> dicomNumbers(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxCount) {
  constexpr std::size_t kMaxNumberText = 64;
  if (!bytesOf(ds, tag)) return std::nullopt;
  std::vector<double> out;
  for (const std::string& word : dicomTexts(ds, tag, maxCount * kMaxNumberText, maxCount)) {
    std::string w = word;
    if (!w.empty() && w.front() == '+') w.erase(0, 1);
    double v = 0.0;
    const auto [end, ec] = std::from_chars(w.data(), w.data() + w.size(), v);
    if (w.empty() || ec != std::errc() || end != w.data() + w.size() || !std::isfinite(v)) return std::nullopt;
    out.push_back(v);
  }
  if (out.empty()) return std::nullopt;
  return out;
}

std::optional<std::vector<std::uint16_t>> dicomUnsignedShorts(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxCount) {
  const gdcm::ByteValue* value = bytesOf(ds, tag);
  if (!value || !value->GetPointer() || value->GetLength() % 2 != 0 || value->GetLength() / 2 > maxCount ||
      value->GetLength() == 0) {
    return std::nullopt;
  }
  std::vector<std::uint16_t> out(value->GetLength() / 2);
  const auto* p = reinterpret_cast<const unsigned char*>(value->GetPointer());
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<std::uint16_t>(p[2 * i] | (p[2 * i + 1] << 8));
  return out;
}

std::optional<std::vector<float>> dicomFloats(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxCount) {
  const gdcm::ByteValue* value = bytesOf(ds, tag);
  if (!value || !value->GetPointer() || value->GetLength() % 4 != 0 || value->GetLength() / 4 > maxCount ||
      value->GetLength() == 0) {
    return std::nullopt;
  }
  std::vector<float> out(value->GetLength() / 4);
  const auto* p = reinterpret_cast<const unsigned char*>(value->GetPointer());
  for (std::size_t i = 0; i < out.size(); ++i) {
    const std::uint32_t bits = static_cast<std::uint32_t>(p[4 * i]) | (static_cast<std::uint32_t>(p[4 * i + 1]) << 8) |
                               (static_cast<std::uint32_t>(p[4 * i + 2]) << 16) | (static_cast<std::uint32_t>(p[4 * i + 3]) << 24);
    std::memcpy(&out[i], &bits, 4);
  }
  return out;
}

DicomSequence::DicomSequence(const gdcm::DataSet& ds, const gdcm::Tag& tag) {
  if (!ds.FindDataElement(tag)) return;
  const gdcm::DataElement& de = ds.GetDataElement(tag);
  items_ = de.GetValueAsSQ();
}

std::size_t DicomSequence::size() const { return items_ ? items_->GetNumberOfItems() : 0; }

const gdcm::DataSet& DicomSequence::item(std::size_t i) const { return items_->GetItem(i + 1).GetNestedDataSet(); }

void putText(gdcm::DataSet& ds, const gdcm::Tag& tag, gdcm::VR vr, std::string_view value) {
  std::string padded(value);
  if (padded.size() % 2 != 0) padded.push_back(vr == gdcm::VR::UI ? '\0' : ' ');
  gdcm::DataElement de(tag);
  de.SetVR(vr);
  de.SetByteValue(padded.data(), static_cast<gdcm::VL::Type>(padded.size()));
  ds.Replace(de);
}

void putUnsignedShort(gdcm::DataSet& ds, const gdcm::Tag& tag, std::uint16_t value) {
  const char bytes[2] = {static_cast<char>(value & 0xff), static_cast<char>(value >> 8)};
  gdcm::DataElement de(tag);
  de.SetVR(gdcm::VR::US);
  de.SetByteValue(bytes, 2);
  ds.Replace(de);
}

void putFloats(gdcm::DataSet& ds, const gdcm::Tag& tag, const std::vector<float>& values) {
  std::vector<char> bytes(values.size() * 4);
  for (std::size_t i = 0; i < values.size(); ++i) {
    std::uint32_t bits = 0;
    std::memcpy(&bits, &values[i], 4);
    for (int k = 0; k < 4; ++k) bytes[4 * i + static_cast<std::size_t>(k)] = static_cast<char>((bits >> (8 * k)) & 0xff);
  }
  putBytes(ds, tag, gdcm::VR::FL, bytes);
}

void putBytes(gdcm::DataSet& ds, const gdcm::Tag& tag, gdcm::VR vr, const std::vector<char>& bytes) {
  gdcm::DataElement de(tag);
  de.SetVR(vr);
  de.SetByteValue(bytes.data(), static_cast<gdcm::VL::Type>(bytes.size()));
  ds.Replace(de);
}

void putSequence(gdcm::DataSet& ds, const gdcm::Tag& tag, const std::vector<gdcm::DataSet>& items) {
  gdcm::SmartPointer<gdcm::SequenceOfItems> sq = new gdcm::SequenceOfItems();
  sq->SetLengthToUndefined();
  for (const gdcm::DataSet& nested : items) {
    gdcm::Item item;
    item.SetVLToUndefined();
    item.SetNestedDataSet(nested);
    sq->AddItem(item);
  }
  gdcm::DataElement de(tag);
  de.SetVR(gdcm::VR::SQ);
  de.SetValue(*sq);
  de.SetVLToUndefined();
  ds.Replace(de);
}

}  // namespace unveil::detail
