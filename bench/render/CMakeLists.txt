# unveil_render_bench: frames per second and samples per second of a backend over a grid of variants.
add_executable(unveil_render_bench render_bench.cpp)
target_link_libraries(unveil_render_bench PRIVATE unveil_app unveil_render unveil_warnings nlohmann_json::nlohmann_json)
# unveil_march_cost: one view on the CPU backend, for callgrind instruction counts and bit-for-bit image comparisons.
add_executable(unveil_march_cost march_cost.cpp)
target_link_libraries(unveil_march_cost PRIVATE unveil_render unveil_warnings)
# unveil_tile_cost: where a frame's work is, tile by tile, as the card marches it (or with the CPU's cell distances).
add_executable(unveil_tile_cost tile_cost.cpp)
target_link_libraries(unveil_tile_cost PRIVATE unveil_app unveil_render unveil_warnings nlohmann_json::nlohmann_json)
