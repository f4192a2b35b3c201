# unveil_load_peak_rss: the peak memory of loading hostile volume files, each in a process of its own.
add_executable(unveil_load_peak_rss load_peak_rss.cpp)
target_link_libraries(unveil_load_peak_rss PRIVATE unveil_render ZLIB::ZLIB unveil_warnings)
