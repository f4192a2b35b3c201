# Benchmarks: one folder each (render: the renderer's frame rates; loadgen: the server under load; assist: the
# candidate finder on labelled bags).
file(GLOB UNVEIL_BENCH_DIRS LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${UNVEIL_BENCH_DIRS})
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
