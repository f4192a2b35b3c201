# The vector library: polylines (trajectories, streamlines) rasterised into density volumes, their readers, NRRD output;
# FFTW for the CPU FFT path, and the CUDA path (cuFFT) when the build has CUDA.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)
find_library(FFTW3F_THREADS_LIBRARY NAMES fftw3f_threads REQUIRED)

set(UNVEIL_VECTOR_SOURCES rasterizer.cpp fft_convolve.cpp readers.cpp vtk_polydata.cpp nrrd_writer.cpp streamlines.cpp
  track_analysis.cpp)
if(UNVEIL_HAVE_CUDA)
  list(APPEND UNVEIL_VECTOR_SOURCES cuda/gpu_rasterizer.cu)
endif()
add_library(unveil_vector STATIC ${UNVEIL_VECTOR_SOURCES})
target_include_directories(unveil_vector PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(unveil_vector
  PUBLIC unveil_render unveil_protocol Threads::Threads
  PRIVATE unveil_warnings ZLIB::ZLIB nlohmann_json::nlohmann_json ${FFTW3F_THREADS_LIBRARY} PkgConfig::FFTW3F)
if(UNVEIL_HAVE_CUDA)
  set_target_properties(unveil_vector PROPERTIES CUDA_RUNTIME_LIBRARY Static)
  target_compile_options(unveil_vector PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr -lineinfo>)
  target_link_libraries(unveil_vector PRIVATE CUDA::cufft)
endif()
