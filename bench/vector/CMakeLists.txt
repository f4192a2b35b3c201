# unveil_vector_bench: rasterisation time against point count, grid size and method.
add_executable(unveil_vector_bench vector_bench.cpp)
target_link_libraries(unveil_vector_bench PRIVATE unveil_vector unveil_warnings)
