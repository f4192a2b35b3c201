// The DICOM element-length walk (see dicom_length_check.h), shared by the DICOM and DICOS loaders.
#include "render/io/dicom_length_check.h"

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <string>

#include <gdcmDict.h>
#include <gdcmDicts.h>
#include <gdcmGlobal.h>
#include <gdcmTag.h>
#include <gdcmVR.h>

#include "render/io/io_common.h"

namespace unveil::detail {

namespace {

// GDCM allocates every element's declared length before it reads the value, so a few bytes that claim a gigabyte
// cost a gigabyte. This walks the file's elements first (DICOM Part 10: the preamble, the meta group, then the
// data set in its transfer syntax, into sequences, items and encapsulated fragments) and refuses any length that
// reaches past its container or the end of the file, and nesting deeper than kMaxNesting, before GDCM sees it.
class ElementLengthCheck {
 public:
  ElementLengthCheck(std::istream& in, std::uint64_t size, const std::filesystem::path& path, const char* kind,
                     bool requireImage)
      : in_(in), size_(size), path_(path), kind_(kind), requireImage_(requireImage) {}

  void run() {
    if (size_ < 132) damaged("shorter than the DICOM preamble");
    seek(128);
    char magic[4];
    readBytes(magic, 4);
    if (std::memcmp(magic, "DICM", 4) != 0) {
      damaged("no DICM marker after the 128-byte preamble (only DICOM Part 10 files are read)");
    }
    const Syntax meta{true, false};
    std::string transferSyntax;
    while (position_ + 4 <= size_ && peekGroup(meta) == 0x0002) {
      const Header h = readHeader(meta, size_);
      if (h.length == kUndefined) damaged("an undefined length in the file meta information");
      // GDCM's reader of the meta group asserts on a sequence there.
      if (is(h, "SQ")) damaged("a sequence in the file meta information");
      if (h.group == 0x0002 && h.element == 0x0010) {
        if (h.length > 256) damaged("an overlong transfer syntax UID");
        transferSyntax.resize(h.length);
        readBytes(transferSyntax.data(), h.length);
        while (!transferSyntax.empty() && (transferSyntax.back() == '\0' || transferSyntax.back() == ' ')) {
          transferSyntax.pop_back();
        }
      } else {
        skipValue(h, meta, size_, 0);
      }
    }
    if (transferSyntax.empty()) damaged("no transfer syntax in the file meta information");
    // GDCM reads the tag after the meta group to see where the group ends, and asserts when there is none.
    if (size_ - position_ < 4) damaged("no data set after the file meta information");
    if (transferSyntax == "1.2.840.10008.1.2.1.99") {
      throwVolumeError(path_, "the deflated transfer syntax is not supported");
    }
    Syntax data{true, false};
    if (transferSyntax == "1.2.840.10008.1.2") data.explicitVr = false;
    if (transferSyntax == "1.2.840.10008.1.2.2") data.bigEndian = true;
    walkElements(data, size_, 0, false);
    if (requireImage_) {
      // Without these GDCM's image reader takes other paths, some of which assert on the rest of the file.
      if (!topLevel_.rows || !topLevel_.columns || !topLevel_.bitsAllocated || !topLevel_.pixelData) {
        damaged("no rows, columns, bits allocated or pixel data in the data set");
      }
    }
  }

 private:
  static constexpr std::uint32_t kUndefined = 0xFFFFFFFFu;
  static constexpr int kMaxNesting = 16;
  struct Syntax {
    bool explicitVr;
    bool bigEndian;
  };
  struct Header {
    std::uint16_t group = 0, element = 0;
    char vr[2] = {0, 0};
    std::uint32_t length = 0;
    bool isItemTag() const { return group == 0xFFFE; }
  };

  [[noreturn]] void damaged(const std::string& what) {
    throwVolumeError(path_, std::string("not a readable ") + kind_ + " (damaged or truncated): " + what);
  }

  void seek(std::uint64_t offset) {
    in_.clear();
    in_.seekg(static_cast<std::streamoff>(offset));
    if (!in_) damaged("cannot seek");
    position_ = offset;
  }
  void readBytes(char* dst, std::uint64_t count) {
    if (count > size_ - position_) damaged("an element runs past the end of the file");
    in_.read(dst, static_cast<std::streamsize>(count));
    if (static_cast<std::uint64_t>(in_.gcount()) != count) damaged("a read failed");
    position_ += count;
  }
  std::uint32_t number(const unsigned char* b, int bytes, bool bigEndian) const {
    std::uint32_t v = 0;
    for (int i = 0; i < bytes; ++i) {
      const int shift = bigEndian ? 8 * (bytes - 1 - i) : 8 * i;
      v |= static_cast<std::uint32_t>(b[i]) << shift;
    }
    return v;
  }
  std::uint16_t peekGroup(Syntax syntax) {
    unsigned char b[2];
    readBytes(reinterpret_cast<char*>(b), 2);
    seek(position_ - 2);
    return static_cast<std::uint16_t>(number(b, 2, syntax.bigEndian));
  }
  static bool hasLongLength(const char* vr) {
    static const char* kLong[] = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
    for (const char* v : kLong) {
      if (vr[0] == v[0] && vr[1] == v[1]) return true;
    }
    return false;
  }
  static bool isKnownVr(const char* vr) {
    static const char* kAll[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS", "LO", "LT", "OB", "OD",
                                 "OF", "OL", "OV", "OW", "PN", "SH", "SL", "SQ", "SS", "ST", "SV", "TM", "UC", "UI",
                                 "UL", "UN", "UR", "US", "UT", "UV"};
    for (const char* v : kAll) {
      if (vr[0] == v[0] && vr[1] == v[1]) return true;
    }
    return false;
  }
  bool is(const Header& h, const char* vr) const { return h.vr[0] == vr[0] && h.vr[1] == vr[1]; }

  // The tag, VR and length at the current position; the whole header must lie before `end`.
  Header readHeader(Syntax syntax, std::uint64_t end) {
    if (end - position_ < 8) damaged("an element header runs past its container");
    unsigned char b[8];
    readBytes(reinterpret_cast<char*>(b), 8);
    Header h;
    h.group = static_cast<std::uint16_t>(number(b, 2, syntax.bigEndian));
    h.element = static_cast<std::uint16_t>(number(b + 2, 2, syntax.bigEndian));
    if (h.isItemTag() || !syntax.explicitVr) {
      h.length = number(b + 4, 4, syntax.bigEndian);
      return h;
    }
    h.vr[0] = static_cast<char>(b[4]);
    h.vr[1] = static_cast<char>(b[5]);
    if (!isKnownVr(h.vr)) damaged("an unknown value representation");
    if (!hasLongLength(h.vr)) {
      h.length = number(b + 6, 2, syntax.bigEndian);
      return h;
    }
    if (end - position_ < 4) damaged("an element header runs past its container");
    unsigned char l[4];
    readBytes(reinterpret_cast<char*>(l), 4);
    h.length = number(l, 4, syntax.bigEndian);
    return h;
  }

  void checkLength(std::uint32_t length, std::uint64_t end) {
    if (length > end - position_) {
      damaged("an element claims " + std::to_string(length) + " bytes, its container has " +
              std::to_string(end - position_) + " left");
    }
  }

  // The image elements GDCM reads into its pixel format and geometry with asserts on their form (a value
  // representation other than the dictionary's, a US value that is not one number, samples per pixel other than
  // 1, 3 or 4 abort the process): their form is checked here, wherever they appear (icon images too).
  struct ImageElement {
    std::uint16_t group, element;
    const char* vr;
    const char* name;
  };
  static const ImageElement* imageElement(const Header& h) {
    static const ImageElement kElements[] = {
        {0x0028, 0x0002, "US", "samples per pixel"},  {0x0028, 0x0004, "CS", "photometric interpretation"},
        {0x0028, 0x0006, "US", "planar configuration"}, {0x0028, 0x0008, "IS", "number of frames"},
        {0x0028, 0x0010, "US", "rows"},                {0x0028, 0x0011, "US", "columns"},
        {0x0028, 0x0030, "DS", "pixel spacing"},       {0x0028, 0x0100, "US", "bits allocated"},
        {0x0028, 0x0101, "US", "bits stored"},         {0x0028, 0x0102, "US", "high bit"},
        {0x0028, 0x0103, "US", "pixel representation"}, {0x0028, 0x1052, "DS", "rescale intercept"},
        {0x0028, 0x1053, "DS", "rescale slope"},       {0x0020, 0x0032, "DS", "image position"},
        {0x0020, 0x0037, "DS", "image orientation"}};
    for (const ImageElement& e : kElements) {
      if (e.group == h.group && e.element == h.element) return &e;
    }
    return nullptr;
  }
  void checkImageElement(const ImageElement& e, const Header& h, Syntax syntax, int depth) {
    if (syntax.explicitVr && !is(h, e.vr)) {
      damaged(std::string("the ") + e.name + " has the value representation " + std::string(h.vr, 2) + ", not " + e.vr);
    }
    if (requireImage_ && e.element == 0x0004) return checkPhotometricInterpretation(h);
    if (std::strcmp(e.vr, "US") != 0) return;
    if (h.length != 2) damaged(std::string("the ") + e.name + " is not one 16-bit number");
    unsigned char b[2];
    readBytes(reinterpret_cast<char*>(b), 2);
    seek(position_ - 2);
    const std::uint32_t value = number(b, 2, syntax.bigEndian);
    if (e.element == 0x0002 && value != 1 && value != 3 && value != 4) {
      damaged("samples per pixel " + std::to_string(value) + " (DICOM allows 1, 3 or 4)");
    }
    // GDCM's image reader asserts that an image without a photometric interpretation has one sample per pixel;
    // a volume's slice has one anyway.
    if (requireImage_ && depth == 0 && e.element == 0x0002 && value != 1) {
      throwVolumeError(path_, "colour images are not supported (one sample per pixel)");
    }
  }

  // For GDCM's image reader (icon images included): it asserts on a photometric interpretation it does not know
  // and on a palette colour image whose lookup tables are missing or segmented. A volume's slices are grey, so
  // only the two grey interpretations pass, for icon images as well.
  void checkPhotometricInterpretation(const Header& h) {
    char value[16] = {};
    const std::uint32_t n = std::min<std::uint32_t>(h.length, sizeof value);
    readBytes(value, n);
    seek(position_ - n);
    std::string text(value, n);
    while (!text.empty() && (text.back() == ' ' || text.back() == '\0')) text.pop_back();
    if (h.length > sizeof value || (text != "MONOCHROME1" && text != "MONOCHROME2")) {
      throwVolumeError(path_, "photometric interpretation '" + printable(text) +
                                  "': only grey images (MONOCHROME1 or MONOCHROME2) are read as volumes");
    }
  }
  static std::string printable(const std::string& text) {
    std::string out;
    for (const char c : text) out += (c >= 0x20 && c < 0x7F) ? c : '?';
    return out;
  }

  // GDCM's image reader takes the image's geometry, pixel format and rescaling from attributes of these groups
  // (and of their functional group sequences), each asserting that the element's value representation is the
  // dictionary's: equipment and acquisition, position, image pixel, nuclear medicine, RT image and dose.
  static bool imageGroup(std::uint16_t group) {
    return group == 0x0018 || group == 0x0020 || group == 0x0028 || group == 0x0054 || group == 0x3002 ||
           group == 0x3004;
  }
  void checkDictionaryVr(const Header& h) {
    const gdcm::VR dictionaryVr =
        gdcm::Global::GetInstance().GetDicts().GetPublicDict().GetDictEntry(gdcm::Tag(h.group, h.element)).GetVR();
    if (dictionaryVr == gdcm::VR::INVALID || dictionaryVr == gdcm::VR::UN || dictionaryVr == gdcm::VR::VR_END) return;
    const char vr[3] = {h.vr[0], h.vr[1], '\0'};
    if (dictionaryVr.Compatible(gdcm::VR(gdcm::VR::GetVRTypeFromFile(vr)))) return;
    char tag[16];
    std::snprintf(tag, sizeof tag, "(%04X,%04X)", h.group, h.element);
    damaged(std::string("the element ") + tag + " has the value representation " + printable(std::string(h.vr, 2)) +
            ", not the dictionary's " + gdcm::VR::GetVRString(dictionaryVr));
  }

  // The retired ACR-NEMA recognition code (0008,0010): GDCM's image reader asserts that one it finds names
  // ACR-NEMA or MIPS 2.0 (found by fuzzing).
  void checkRecognitionCode(const Header& h, std::uint64_t end) {
    checkLength(h.length, end);
    char value[8] = {};
    const std::uint32_t n = std::min<std::uint32_t>(h.length, sizeof value);
    readBytes(value, n);
    seek(position_ - n);
    const std::string code(value, n);
    if (!code.starts_with("ACR-NEMA") && !code.starts_with("ACRNEMA") && !code.starts_with("MIPS 2.0")) {
      damaged("a recognition code (0008,0010) that names neither ACR-NEMA nor MIPS 2.0");
    }
  }

  // Elements up to `end`, or up to an item delimiter when `inItem` (an item of undefined length).
  void walkElements(Syntax syntax, std::uint64_t end, int depth, bool inItem) {
    while (position_ < end) {
      const Header h = readHeader(syntax, end);
      if (h.isItemTag()) {
        if (inItem && h.element == 0xE00D) return;
        damaged("an item tag among the elements of a data set");
      }
      if (const ImageElement* e = imageElement(h)) {
        checkLength(h.length, end);
        checkImageElement(*e, h, syntax, depth);
      } else if (requireImage_ && syntax.explicitVr && imageGroup(h.group)) {
        checkDictionaryVr(h);
      }
      if (depth == 0 && h.group == 0x0008 && h.element == 0x0010 && h.length != 0) checkRecognitionCode(h, end);
      if (depth == 0) {
        topLevel_.rows |= h.group == 0x0028 && h.element == 0x0010;
        topLevel_.columns |= h.group == 0x0028 && h.element == 0x0011;
        topLevel_.bitsAllocated |= h.group == 0x0028 && h.element == 0x0100;
        topLevel_.pixelData |= h.group == 0x7FE0 && h.element == 0x0010;
      }
      skipValue(h, syntax, end, depth);
    }
    if (inItem) damaged("an item of undefined length has no delimiter");
  }

  void skipValue(const Header& h, Syntax syntax, std::uint64_t end, int depth) {
    if (h.length == kUndefined) {
      if (depth >= kMaxNesting) damaged("sequences nested deeper than " + std::to_string(kMaxNesting));
      if (!syntax.explicitVr || is(h, "SQ")) return walkItems(syntax, end, depth + 1, true);
      // An unknown VR of undefined length holds an implicit little-endian sequence.
      if (is(h, "UN")) return walkItems(Syntax{false, false}, end, depth + 1, true);
      if (is(h, "OB") || is(h, "OW")) return walkFragments(syntax, end);
      damaged("an undefined length on a value that cannot have one");
    }
    checkLength(h.length, end);
    const std::uint64_t valueEnd = position_ + h.length;
    bool sequence = syntax.explicitVr && is(h, "SQ");
    if (!syntax.explicitVr && h.length >= 8) {
      // Implicit VR does not say which values are sequences; GDCM takes one that starts with an item for one.
      unsigned char b[4];
      readBytes(reinterpret_cast<char*>(b), 4);
      seek(position_ - 4);
      sequence = number(b, 2, syntax.bigEndian) == 0xFFFE && number(b + 2, 2, syntax.bigEndian) == 0xE000;
    }
    if (sequence) {
      if (depth >= kMaxNesting) damaged("sequences nested deeper than " + std::to_string(kMaxNesting));
      walkItems(syntax, valueEnd, depth + 1, false);
    }
    seek(valueEnd);
  }

  // The items of a sequence up to `end`, or up to the sequence delimiter when `undefinedLength`.
  void walkItems(Syntax syntax, std::uint64_t end, int depth, bool undefinedLength) {
    while (position_ < end) {
      const Header h = readHeader(Syntax{false, syntax.bigEndian}, end);
      if (h.group == 0xFFFE && h.element == 0xE0DD) {
        if (undefinedLength) return;
        continue;
      }
      if (h.group != 0xFFFE || h.element != 0xE000) damaged("a sequence holds something other than items");
      if (h.length == kUndefined) {
        walkElements(syntax, end, depth, true);
      } else {
        checkLength(h.length, end);
        const std::uint64_t itemEnd = position_ + h.length;
        walkElements(syntax, itemEnd, depth, false);
        seek(itemEnd);
      }
    }
    if (undefinedLength) damaged("a sequence of undefined length has no delimiter");
  }

  // Encapsulated pixel data: items of defined length (the offset table, then the fragments) and a delimiter.
  void walkFragments(Syntax syntax, std::uint64_t end) {
    while (position_ < end) {
      const Header h = readHeader(Syntax{false, syntax.bigEndian}, end);
      if (h.group == 0xFFFE && h.element == 0xE0DD) return;
      if (h.group != 0xFFFE || h.element != 0xE000 || h.length == kUndefined) {
        damaged("encapsulated pixel data hold something other than fragments");
      }
      checkLength(h.length, end);
      seek(position_ + h.length);
    }
    damaged("encapsulated pixel data have no delimiter");
  }

  std::istream& in_;
  std::uint64_t size_;
  const std::filesystem::path& path_;
  const char* kind_;
  bool requireImage_;
  struct {
    bool rows = false, columns = false, bitsAllocated = false, pixelData = false;
  } topLevel_;
  std::uint64_t position_ = 0;
};

}  // namespace

void checkDicomElementLengths(std::istream& in, std::uint64_t size, const std::filesystem::path& path,
                              const char* kind, bool requireImage) {
  ElementLengthCheck(in, size, path, kind, requireImage).run();
}

}  // namespace unveil::detail
