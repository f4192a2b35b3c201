# unveil_render_bench: frames per second and samples per second of a backend over a grid of variants.
add_executable(unveil_render_bench render_bench.cpp)
target_link_libraries(unveil_render_bench PRIVATE unveil_app unveil_render unveil_warnings nlohmann_json::nlohmann_json)
# unveil_march_cost: one view on the CPU backend, for callgrind instruction counts and bit-for-bit image comparisons.
add_executable(unveil_march_cost march_cost.cpp)
target_link_libraries(unveil_march_cost PRIVATE unveil_render unveil_warnings)
add_executable(unveil_ray_cost_probe ray_cost_probe.cpp)
target_link_libraries(unveil_ray_cost_probe PRIVATE unveil_app unveil_render unveil_warnings)
