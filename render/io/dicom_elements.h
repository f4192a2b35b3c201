// Private to the DICOS reader and writer: bounded reads of DICOM attributes from GDCM data sets (lengths checked,
// never trusting the file), and writes of the few value representations they need.
#pragma once

#include <gdcmDataSet.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmTag.h>
#include <gdcmVR.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace unveil::detail {

// Text attributes, trimmed of DICOM's padding (spaces, NUL); at most maxBytes are read.
std::optional<std::string> dicomText(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxBytes);
// The values of a multi-valued text attribute ("a\b\c"), at most maxCount.
std::vector<std::string> dicomTexts(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxBytes, std::size_t maxCount);
// Decimal and integer strings (DS, IS), each value finite; nullopt for a missing or malformed attribute.
std::optional<std::vector<double>> dicomNumbers(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxCount);
// Binary little-endian values: US (uint16) and FL (float32); nullopt when the length is not a whole number of
// values or exceeds maxCount.
std::optional<std::vector<std::uint16_t>> dicomUnsignedShorts(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxCount);
std::optional<std::vector<float>> dicomFloats(const gdcm::DataSet& ds, const gdcm::Tag& tag, std::size_t maxCount);

// A sequence attribute's items, kept alive while the view lives. Empty when the attribute is missing or not a
// sequence.
class DicomSequence {
 public:
  DicomSequence(const gdcm::DataSet& ds, const gdcm::Tag& tag);
  std::size_t size() const;
  // Item i (0-based) of the sequence.
  const gdcm::DataSet& item(std::size_t i) const;

 private:
  gdcm::SmartPointer<gdcm::SequenceOfItems> items_;
};

// Writers: text padded to even length as DICOM requires (UI with NUL, others with spaces).
void putText(gdcm::DataSet& ds, const gdcm::Tag& tag, gdcm::VR vr, std::string_view value);
void putUnsignedShort(gdcm::DataSet& ds, const gdcm::Tag& tag, std::uint16_t value);
void putFloats(gdcm::DataSet& ds, const gdcm::Tag& tag, const std::vector<float>& values);
void putBytes(gdcm::DataSet& ds, const gdcm::Tag& tag, gdcm::VR vr, const std::vector<char>& bytes);
void putSequence(gdcm::DataSet& ds, const gdcm::Tag& tag, const std::vector<gdcm::DataSet>& items);

}  // namespace unveil::detail
