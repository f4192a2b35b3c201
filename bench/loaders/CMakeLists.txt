# unveil_load_peak_rss: the peak memory of loading hostile volume files, each in a process of its own.
add_executable(unveil_load_peak_rss load_peak_rss.cpp)
target_link_libraries(unveil_load_peak_rss PRIVATE unveil_render ZLIB::ZLIB unveil_warnings)
# unveil_decode_bench: a 512^3 load in the process and through `unveil decode`, alternating, with their ratio.
add_executable(unveil_decode_bench decode_process_bench.cpp)
target_link_libraries(unveil_decode_bench PRIVATE unveil_render unveil_vector unveil_warnings)
if(TARGET unveil)
  target_compile_definitions(unveil_decode_bench PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
  add_dependencies(unveil_decode_bench unveil)
else()
  target_compile_definitions(unveil_decode_bench PRIVATE UNVEIL_EXECUTABLE="unveil")
endif()
# unveil_next_bag_bench: scans not yet resident, each decoded in the child, made a LoadedVolume, added to the
# backend and rendered once, each step timed (p50, p99).
add_executable(unveil_next_bag_bench next_bag_bench.cpp)
target_link_libraries(unveil_next_bag_bench PRIVATE unveil_session unveil_render unveil_warnings
                      nlohmann_json::nlohmann_json)
if(TARGET unveil)
  target_compile_definitions(unveil_next_bag_bench PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
  add_dependencies(unveil_next_bag_bench unveil)
else()
  target_compile_definitions(unveil_next_bag_bench PRIVATE UNVEIL_EXECUTABLE="unveil")
endif()
# unveil_volume_tables_bench: the CPU's per-volume tables of one bag built with each thread count in turn, beside
# spinning threads if asked (p50, p99 per table and count).
add_executable(unveil_volume_tables_bench volume_tables_bench.cpp)
target_link_libraries(unveil_volume_tables_bench PRIVATE unveil_render unveil_warnings nlohmann_json::nlohmann_json)
