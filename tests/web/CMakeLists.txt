# End-to-end tests of the web client (label web): headless Chromium against `unveil serve`; skipped without them.
if(NOT UNVEIL_BUILD_SERVER)
  return()
endif()

# The lens path test's volumes: a gap scene and its occluders alone, written by the test itself.
add_executable(unveil_gap_scene_writer gap_scene_writer.cpp)
target_link_libraries(unveil_gap_scene_writer PRIVATE unveil_render unveil_vector nlohmann_json::nlohmann_json)

find_program(UNVEIL_NODE_EXECUTABLE NAMES node nodejs)
if(UNVEIL_NODE_EXECUTABLE)
  add_test(NAME web_client_e2e
           COMMAND ${UNVEIL_NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/run_tests.mjs
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
else()
  add_test(NAME web_client_e2e COMMAND ${CMAKE_COMMAND} -E echo "skipped: node is not installed")
endif()
# Two processors: the browser and the server's render workers should not fight with other tests for the cores.
# The link quality test alone takes a minute or two (it waits for a throttled link to drain).
set_tests_properties(web_client_e2e PROPERTIES
  LABELS web
  SKIP_RETURN_CODE 77
  TIMEOUT 520
  PROCESSORS 2
  ENVIRONMENT "UNVEIL_BINARY=$<TARGET_FILE:unveil>;UNVEIL_GAP_SCENE_WRITER=$<TARGET_FILE:unveil_gap_scene_writer>;UNVEIL_WEB_DIR=${PROJECT_SOURCE_DIR}/web;UNVEIL_WEB_ARTIFACTS=${UNVEIL_TEST_OUTPUT_DIR}/web;XDG_STATE_HOME=${UNVEIL_TEST_OUTPUT_DIR}/web-state")

# The served OpenAPI document passes a real OpenAPI validator (@apidevtools/swagger-parser), as client generators
# need; no browser involved.
if(UNVEIL_NODE_EXECUTABLE)
  add_test(NAME openapi_document_validates
           COMMAND ${UNVEIL_NODE_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/validate_openapi.mjs
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(openapi_document_validates PROPERTIES
    LABELS cpu
    SKIP_RETURN_CODE 77
    TIMEOUT 120
    ENVIRONMENT "UNVEIL_BINARY=$<TARGET_FILE:unveil>;UNVEIL_WEB_DIR=${PROJECT_SOURCE_DIR}/web;XDG_STATE_HOME=${UNVEIL_TEST_OUTPUT_DIR}/web-state")
endif()
