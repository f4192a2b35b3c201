# unveil: headless volume rendering server with the obstruction-free fish-eye lens.
cmake_minimum_required(VERSION 3.25)
# Line tables, not full debug information, by default: backtraces keep file and line, and a build from nothing
# takes about a third less time on a small machine. Pass -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O2 -g -DNDEBUG" to debug.
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG" CACHE STRING "C++ flags of RelWithDebInfo builds")
project(unveil LANGUAGES CXX VERSION 0.1.0)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(UNVEIL_WITH_CUDA "Build the CUDA backend when nvcc is found" ON)
option(UNVEIL_WERROR "Treat compiler warnings as errors" OFF)
option(UNVEIL_BUILD_SERVER "Build the HTTP/WebSocket server (Boost.Beast, spdlog)" ON)
option(UNVEIL_BUILD_BENCH "Build the benchmarks and the load generator (bench/)" ON)
# Extra flags for the transport (server/, tests/server/), whose Beast templates take most of the compile time and
# whose speed matters little in some builds: the sanitizer build of scripts/test.sh passes -O0.
set(UNVEIL_TRANSPORT_CXX_FLAGS "" CACHE STRING "Extra C++ flags for server/ and tests/server/")
option(UNVEIL_FUZZ "Build only the libFuzzer targets in fuzz/ (clang: CC=clang CXX=clang++, own build folder)" OFF)
if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
  set(CMAKE_CUDA_ARCHITECTURES 90)
endif()

set(UNVEIL_HAVE_CUDA OFF)
if(UNVEIL_WITH_CUDA)
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    enable_language(CUDA)
    find_package(CUDAToolkit REQUIRED)
    # CMake 3.25 does not know nvcc 13's C++20 flag: name it.
    set(CMAKE_CUDA20_STANDARD_COMPILE_OPTION "-std=c++20")
    set(CMAKE_CUDA20_EXTENSION_COMPILE_OPTION "-std=c++20")
    set(CMAKE_CUDA_STANDARD 20)
    set(CMAKE_CUDA_STANDARD_REQUIRED ON)
    set(UNVEIL_HAVE_CUDA ON)
  endif()
endif()
message(STATUS "unveil: CUDA backend ${UNVEIL_HAVE_CUDA}")

# Warnings for our own C++ code; CUDA gets them through the host compiler.
add_library(unveil_warnings INTERFACE)
target_compile_options(unveil_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion>
  $<$<AND:$<COMPILE_LANGUAGE:CXX>,$<BOOL:${UNVEIL_WERROR}>>:-Werror>)

find_package(Threads REQUIRED)
find_package(ZLIB REQUIRED)
find_package(PNG REQUIRED)
find_package(libjpeg-turbo REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
list(APPEND CMAKE_MODULE_PATH /usr/lib/x86_64-linux-gnu/cmake/OpenVDB)
find_package(OpenVDB REQUIRED)
find_package(spdlog REQUIRED)
if(UNVEIL_BUILD_SERVER)
  find_package(Boost 1.74 REQUIRED COMPONENTS system)
  find_package(OpenSSL REQUIRED)
endif()

enable_testing()

if(UNVEIL_FUZZ)
  # The fuzz build compiles the sources it fuzzes itself, instrumented; nothing else is configured there.
  add_subdirectory(fuzz)
  return()
endif()

add_subdirectory(render)
add_subdirectory(vector)
add_subdirectory(protocol)
add_subdirectory(screening)
add_subdirectory(session)
if(UNVEIL_BUILD_SERVER)
  add_subdirectory(server)
endif()
add_subdirectory(app)
add_subdirectory(tests)
if(UNVEIL_BUILD_BENCH)
  add_subdirectory(bench)
endif()
