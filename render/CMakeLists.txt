# The render library: core (header-only, host/device), volumes and loaders, CPU backend, images, demo data, the
# bag packer, threat image projection, the threat-candidate search, and the CUDA backend when nvcc is available.
file(GLOB UNVEIL_RENDER_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/io/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/volume/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/view/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/cpu/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/image/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/demo/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/pack/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/lens/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/tip/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/assist/*.cpp)
if(UNVEIL_HAVE_CUDA)
  file(GLOB UNVEIL_CUDA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cuda/*.cu ${CMAKE_CURRENT_SOURCE_DIR}/cuda/*.cpp
    ${CMAKE_CURRENT_SOURCE_DIR}/tip/*.cu)
  list(APPEND UNVEIL_RENDER_SOURCES ${UNVEIL_CUDA_SOURCES})
endif()
add_library(unveil_render STATIC ${UNVEIL_RENDER_SOURCES})
# The lens path grid classifies voxel values as the device does: no fused multiply-adds on the host either.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/lens/lens_path_grid.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
# The normals' loops vectorise only where sqrt sets no errno and a float operation may run for a lane whose result
# is then not taken (no traps); neither changes a value (render/volume/normal_volume.cpp).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/volume/normal_volume.cpp PROPERTIES COMPILE_OPTIONS
                            "-fno-math-errno;-fno-trapping-math")
# The CPU backend's tile code is where a CPU frame spends its time: at -O3 it takes 5 to 7 % fewer instructions
# than at -O2 (RelWithDebInfo) on the real scans, and gives the same images bit for bit (bench/RESULTS.md, "real
# scans").
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/cpu/cpu_renderer.cpp PROPERTIES COMPILE_OPTIONS -O3)
# GDCM reads DICOM series (io/dicom_loader.cpp).
find_package(GDCM REQUIRED)
target_link_libraries(unveil_render PRIVATE gdcmMSFF)
target_include_directories(unveil_render PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(unveil_render
  PUBLIC Threads::Threads
  PRIVATE unveil_warnings ZLIB::ZLIB PNG::PNG libjpeg-turbo::turbojpeg OpenVDB::openvdb nlohmann_json::nlohmann_json)
if(UNVEIL_HAVE_CUDA)
  target_compile_definitions(unveil_render PUBLIC UNVEIL_HAVE_CUDA=1)
  set_target_properties(unveil_render PROPERTIES CUDA_RUNTIME_LIBRARY Static)
  target_compile_options(unveil_render PRIVATE
    $<$<COMPILE_LANGUAGE:CUDA>:--use_fast_math -lineinfo --expt-relaxed-constexpr -Xptxas=-v>)
  target_link_libraries(unveil_render PUBLIC CUDA::cudart_static ${CMAKE_DL_LIBS})
endif()
