// Reader of VTK legacy PolyData files (.vtk): their LINES cells as polylines, ASCII or BINARY, both cell layouts.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "vector/polyline.h"

namespace unveil::vector {

// `bytes` is the whole file. Coordinates are taken as millimetres. Throws TrackReadError naming the file and what
// is wrong (not PolyData, no LINES, truncated data, counts that do not fit the file, indices out of range).
std::vector<Polyline> readVtkPolyDataLines(const std::filesystem::path& path, const std::string& bytes);

}  // namespace unveil::vector
