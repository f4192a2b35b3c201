# unveil_export_raw: writes a volume (the demo bag or any --volume source) as raw voxels plus a small JSON header,
# for the VTK comparison.
add_executable(unveil_export_raw export_raw.cpp)
target_link_libraries(unveil_export_raw PRIVATE unveil_app unveil_render unveil_warnings nlohmann_json::nlohmann_json)
