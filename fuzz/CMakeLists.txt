# libFuzzer targets (UNVEIL_FUZZ=ON, clang): one per kind of hostile input, over the project's own sources compiled
# here with the fuzzer's coverage and AddressSanitizer/UndefinedBehaviorSanitizer; scripts/fuzz.sh builds and runs them.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "UNVEIL_FUZZ needs clang (configure with CC=clang CXX=clang++ in a build folder of its own)")
endif()

find_package(GDCM REQUIRED)

# Instrumentation for everything compiled here; the fuzzer's main only for the targets.
set(UNVEIL_FUZZ_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
add_compile_options(-fsanitize=fuzzer-no-link ${UNVEIL_FUZZ_SANITIZERS})
add_link_options(${UNVEIL_FUZZ_SANITIZERS})

# A static library of project sources, instrumented: unveil_fuzz_library(NAME SOURCES ... LIBS ...).
function(unveil_fuzz_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PUBLIC ${ARG_LIBS} PRIVATE unveil_warnings)
endfunction()

file(GLOB UNVEIL_FUZZ_IO_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/render/io/*.cpp)
unveil_fuzz_library(unveil_fuzz_io
  SOURCES ${UNVEIL_FUZZ_IO_SOURCES} ${PROJECT_SOURCE_DIR}/render/volume/volume.cpp
          ${PROJECT_SOURCE_DIR}/render/volume/huge_pages.cpp
  LIBS Threads::Threads ZLIB::ZLIB OpenVDB::openvdb nlohmann_json::nlohmann_json gdcmMSFF)
file(GLOB UNVEIL_FUZZ_PROTOCOL_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/protocol/*.cpp)
unveil_fuzz_library(unveil_fuzz_protocol SOURCES ${UNVEIL_FUZZ_PROTOCOL_SOURCES} LIBS nlohmann_json::nlohmann_json)
unveil_fuzz_library(unveil_fuzz_vector
  SOURCES ${PROJECT_SOURCE_DIR}/vector/readers.cpp ${PROJECT_SOURCE_DIR}/vector/vtk_polydata.cpp
  LIBS unveil_fuzz_protocol ZLIB::ZLIB)

# The HTTP request path: Beast (compiled once here, as the server does), the access guard, the router.
find_package(Boost 1.74 REQUIRED COMPONENTS system)
find_package(OpenSSL REQUIRED)
find_package(spdlog REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(sodium REQUIRED IMPORTED_TARGET libsodium)
unveil_fuzz_library(unveil_fuzz_http
  SOURCES ${PROJECT_SOURCE_DIR}/server/net_impl.cpp ${PROJECT_SOURCE_DIR}/server/access_guard.cpp
          ${PROJECT_SOURCE_DIR}/server/router.cpp ${PROJECT_SOURCE_DIR}/server/routes.cpp
          ${PROJECT_SOURCE_DIR}/server/openapi.cpp ${PROJECT_SOURCE_DIR}/server/static_files.cpp
          ${PROJECT_SOURCE_DIR}/session/access.cpp ${PROJECT_SOURCE_DIR}/session/token_file.cpp
          ${PROJECT_SOURCE_DIR}/session/screening_terms.cpp
          ${PROJECT_SOURCE_DIR}/screening/audit_chain.cpp
          ${PROJECT_SOURCE_DIR}/screening/types.cpp
  LIBS unveil_fuzz_protocol Boost::headers Boost::system OpenSSL::SSL OpenSSL::Crypto spdlog::spdlog PkgConfig::sodium
       Threads::Threads)
target_compile_definitions(unveil_fuzz_http PUBLIC BOOST_ASIO_SEPARATE_COMPILATION BOOST_BEAST_SEPARATE_COMPILATION
  BOOST_ASIO_NO_DEPRECATED)

# Every target, for `cmake --build build-fuzz --target unveil_fuzzers`.
add_custom_target(unveil_fuzzers)

# One target: unveil_add_fuzzer(NAME SOURCES ... LIBS ...) makes the executable fuzz_NAME, whose seeds are
# fuzz/corpus/NAME/ and whose dictionary, when there is one, fuzz/dict/NAME.dict. Adding a target is one line.
function(unveil_add_fuzzer name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(fuzz_${name} ${ARG_SOURCES})
  target_link_libraries(fuzz_${name} PRIVATE ${ARG_LIBS} unveil_warnings)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(unveil_fuzzers fuzz_${name})
endfunction()

# Volume loaders: the fuzzer's bytes become one file, or a small tree of files, in a private folder.
unveil_add_fuzzer(nrrd_attached SOURCES loader_fuzzers.cpp LIBS unveil_fuzz_io)
unveil_add_fuzzer(nrrd_detached SOURCES loader_fuzzers.cpp LIBS unveil_fuzz_io)
unveil_add_fuzzer(metaimage SOURCES loader_fuzzers.cpp LIBS unveil_fuzz_io)
unveil_add_fuzzer(vti SOURCES loader_fuzzers.cpp LIBS unveil_fuzz_io)
unveil_add_fuzzer(nifti SOURCES loader_fuzzers.cpp LIBS unveil_fuzz_io)
unveil_add_fuzzer(raw_sidecar SOURCES loader_fuzzers.cpp LIBS unveil_fuzz_io)
unveil_add_fuzzer(openvdb SOURCES loader_fuzzers.cpp LIBS unveil_fuzz_io)
unveil_add_fuzzer(dicom SOURCES loader_fuzzers.cpp LIBS unveil_fuzz_io)
foreach(loader nrrd_attached nrrd_detached metaimage vti nifti raw_sidecar openvdb dicom)
  string(TOUPPER ${loader} upper)
  target_compile_definitions(fuzz_${loader} PRIVATE UNVEIL_FUZZ_LOADER_${upper}=1)
endforeach()

# Trajectory and streamline readers.
unveil_add_fuzzer(tracks_csv SOURCES vector_fuzzers.cpp LIBS unveil_fuzz_vector)
unveil_add_fuzzer(tracks_json SOURCES vector_fuzzers.cpp LIBS unveil_fuzz_vector)
unveil_add_fuzzer(tracks_gzip SOURCES vector_fuzzers.cpp LIBS unveil_fuzz_vector)
unveil_add_fuzzer(vtk_polydata SOURCES vector_fuzzers.cpp LIBS unveil_fuzz_vector)
foreach(reader tracks_csv tracks_json tracks_gzip vtk_polydata)
  string(TOUPPER ${reader} upper)
  target_compile_definitions(fuzz_${reader} PRIVATE UNVEIL_FUZZ_READER_${upper}=1)
endforeach()

# Protocol readers and the binary frame header.
unveil_add_fuzzer(view_json SOURCES view_json_fuzzer.cpp LIBS unveil_fuzz_protocol)
unveil_add_fuzzer(session_command SOURCES session_command_fuzzer.cpp LIBS unveil_fuzz_protocol)
unveil_add_fuzzer(rest_messages SOURCES rest_messages_fuzzer.cpp LIBS unveil_fuzz_protocol)
unveil_add_fuzzer(json_guard SOURCES json_guard_fuzzer.cpp LIBS unveil_fuzz_protocol)
unveil_add_fuzzer(frame_header SOURCES frame_header_fuzzer.cpp LIBS unveil_fuzz_protocol)
unveil_add_fuzzer(screening_messages SOURCES screening_messages_fuzzer.cpp LIBS unveil_fuzz_protocol)
unveil_add_fuzzer(inbox_names SOURCES inbox_names_fuzzer.cpp LIBS unveil_fuzz_protocol)
unveil_add_fuzzer(http_request SOURCES http_request_fuzzer.cpp LIBS unveil_fuzz_http)
unveil_add_fuzzer(credentials SOURCES credentials_fuzzer.cpp LIBS unveil_fuzz_http)
# The router's screening routes call the screening service, which this target does not build (it would bring the
# store, the renderer and the loaders): the target's router has no service, so those routes answer 503 before any
# call, and the calls' symbols are left unresolved.
target_link_options(fuzz_http_request PRIVATE -no-pie -Wl,--unresolved-symbols=ignore-in-object-files)
target_link_options(fuzz_credentials PRIVATE -no-pie -Wl,--unresolved-symbols=ignore-in-object-files)

# A scanner's Threat Detection Report against a fixed scan geometry.
unveil_add_fuzzer(dicos_tdr SOURCES dicos_tdr_fuzzer.cpp LIBS unveil_fuzz_io)
# Its seeds, written by the project's own report writer (see fuzz/corpus/README.md).
add_executable(unveil_fuzz_tdr_seeds make_tdr_seeds.cpp)
target_link_libraries(unveil_fuzz_tdr_seeds PRIVATE unveil_fuzz_io)

# Uploads of several files: the input as a zip archive, and as multipart parts, each written into a folder.
unveil_add_fuzzer(upload_archive SOURCES upload_archive_fuzzer.cpp LIBS unveil_fuzz_io unveil_fuzz_protocol)

# The OpenVDB seeds, written from the real grids (see fuzz/corpus/README.md).
add_executable(unveil_fuzz_vdb_seeds make_vdb_seeds.cpp)
target_link_libraries(unveil_fuzz_vdb_seeds PRIVATE OpenVDB::openvdb)
