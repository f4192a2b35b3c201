# Tests: one GoogleTest executable per folder, each registered with ctest test by test.
find_package(GTest REQUIRED)
include(GoogleTest)

# Read-only real data beside the checkout, and a folder for artefacts (diff images, screenshots).
set(UNVEIL_SHARED_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" CACHE PATH "Folder of real test data")
set(UNVEIL_TEST_OUTPUT_DIR "${PROJECT_BINARY_DIR}/test-artifacts" CACHE PATH "Where tests write artefacts")
file(MAKE_DIRECTORY ${UNVEIL_TEST_OUTPUT_DIR})

function(unveil_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} unveil_warnings GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    UNVEIL_SHARED_DATA_DIR="${UNVEIL_SHARED_DATA_DIR}"
    UNVEIL_TEST_OUTPUT_DIR="${UNVEIL_TEST_OUTPUT_DIR}"
    UNVEIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set(labels ${ARG_LABELS})
  if(NOT labels)
    set(labels cpu)
  endif()
  # Servers started by tests keep their screening store under the test artefacts, never in the user's home.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${labels}"
    ENVIRONMENT "XDG_STATE_HOME=${UNVEIL_TEST_OUTPUT_DIR}/state")
endfunction()

file(GLOB UNVEIL_TEST_DIRS LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(dir ${UNVEIL_TEST_DIRS})
  get_filename_component(part ${dir} NAME)
  if(part STREQUAL "server" AND NOT UNVEIL_BUILD_SERVER)
    continue()
  endif()
  if(IS_DIRECTORY ${dir} AND EXISTS ${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
