# Threat image projection benchmarks: the lens against projected threats in packed bags, and compositing times.
add_executable(unveil_tip_lens_bench lens_visibility_bench.cpp)
target_link_libraries(unveil_tip_lens_bench PRIVATE unveil_app unveil_session unveil_render unveil_warnings nlohmann_json::nlohmann_json)
target_compile_definitions(unveil_tip_lens_bench PRIVATE UNVEIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_executable(unveil_tip_composite_bench composite_bench.cpp)
target_link_libraries(unveil_tip_composite_bench PRIVATE unveil_render unveil_warnings)
