// The walk over a DICOM Part 10 file's element lengths that runs before GDCM reads the file.
#pragma once

#include <cstdint>
#include <filesystem>
#include <istream>

namespace unveil::detail {

// GDCM allocates every element's declared length before it reads the value, so a few bytes that claim a gigabyte
// cost a gigabyte. This walks the file's elements (the preamble, the meta group, then the data set in its transfer
// syntax, into sequences, items and encapsulated fragments) and throws VolumeError naming `path` for any length
// that reaches past its container or the end of the file, nesting deeper than a few levels, a missing DICM
// marker, the deflated transfer syntax, or an image element (rows, bits, samples per pixel, geometry) whose form
// would trip one of GDCM's asserts. `size` is the opened file's size; the stream is left at an unspecified
// position (clear and seek it before reading again). `kind` names the file in messages ("not a readable KIND").
// With `requireImage` (a file for GDCM's image reader) the data set must also hold rows, columns, bits allocated
// and pixel data, one sample per pixel, no photometric interpretation but MONOCHROME1 or MONOCHROME2, and the
// dictionary's value representation for each element of the image groups.
void checkDicomElementLengths(std::istream& in, std::uint64_t size, const std::filesystem::path& path,
                              const char* kind = "DICOM image", bool requireImage = false);

}  // namespace unveil::detail
