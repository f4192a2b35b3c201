# unveil_export_raw: writes the demo bag as raw voxels plus a small JSON header, for the VTK comparison.
add_executable(unveil_export_raw export_raw.cpp)
target_link_libraries(unveil_export_raw PRIVATE unveil_render unveil_warnings nlohmann_json::nlohmann_json)
