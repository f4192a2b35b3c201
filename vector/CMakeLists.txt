# The vector library: polylines (trajectories, streamlines) rasterised into density volumes, their readers, NRRD output.
add_library(unveil_vector STATIC rasterizer.cpp readers.cpp nrrd_writer.cpp streamlines.cpp)
target_include_directories(unveil_vector PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(unveil_vector
  PUBLIC unveil_render unveil_protocol Threads::Threads
  PRIVATE unveil_warnings ZLIB::ZLIB nlohmann_json::nlohmann_json)
