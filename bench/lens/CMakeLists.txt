# unveil_lens_bench: the lens path's visible-share table over the gap scenes, the search's cost on the CPU and on
# the card, and the before/after pictures of docs/lens.md.
add_executable(unveil_lens_bench lens_bench.cpp)
target_link_libraries(unveil_lens_bench PRIVATE unveil_render unveil_warnings)
