# Server tests: protocol messages and routing without sockets, then the real server on loopback.

# The transport's templates dominate compile time; a build may compile this folder with other flags (the
# sanitizer build of scripts/test.sh: -O0).
add_compile_options(${UNVEIL_TRANSPORT_CXX_FLAGS})

# The loopback client and the helpers every server test shares, compiled once.
add_library(unveil_server_test_support STATIC test_client.cpp server_test_util.cpp router_stack.cpp)
target_link_libraries(unveil_server_test_support PUBLIC unveil_server GTest::gtest PRIVATE unveil_warnings)
target_compile_definitions(unveil_server_test_support PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>"
  UNVEIL_TEST_OUTPUT_DIR="${UNVEIL_TEST_OUTPUT_DIR}")
add_dependencies(unveil_server_test_support unveil)
unveil_add_test(unveil_server_unit_tests
  SOURCES session_messages_test.cpp rest_messages_test.cpp protocol_doc_server_test.cpp
          router_test.cpp openapi_test.cpp static_files_test.cpp
  LIBS unveil_server_test_support)
unveil_add_test(unveil_server_integration_tests
  SOURCES rest_integration_test.cpp session_integration_test.cpp serve_command_test.cpp access_integration_test.cpp
          tls_test.cpp bounded_work_test.cpp identity_first_test.cpp
  LIBS unveil_server_test_support)
# serve --scenario: starts the real executable too.
unveil_add_test(unveil_scenario_serve_tests SOURCES scenario_serve_test.cpp
  LIBS unveil_server_test_support)
# The data directory: every format loaded at start, listed with its provenance (real pieces of shared/data).
unveil_add_test(unveil_server_data_tests SOURCES data_dir_test.cpp LIBS unveil_server_test_support)
# Screening through the server: in-process with SQLite and PostgreSQL (started by the test; SQLite's library to
# tamper with a store past it), the operations figures and token records, the candidate tour, then `unveil serve` as
# a process (kill -9, a damaged store).
find_package(SQLite3 REQUIRED)
unveil_add_test(unveil_screening_server_tests
  SOURCES screening_integration_test.cpp screening_audit_test.cpp screening_session_test.cpp operations_test.cpp
          candidate_tour_server_test.cpp screening_named_claim_test.cpp
  LIBS unveil_server_test_support unveil_temp_postgres SQLite::SQLite3)
target_compile_definitions(unveil_screening_server_tests PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
add_dependencies(unveil_screening_server_tests unveil)
unveil_add_test(unveil_screening_serve_tests SOURCES screening_serve_test.cpp
  LIBS unveil_server_test_support unveil_temp_postgres)
target_compile_definitions(unveil_screening_serve_tests PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
add_dependencies(unveil_screening_serve_tests unveil)
# Every server test decodes volume files with the real `unveil decode` (server_test_util.cpp).
foreach(target unveil_server_unit_tests unveil_server_integration_tests unveil_scenario_serve_tests
        unveil_server_data_tests)
  target_compile_definitions(${target} PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
  add_dependencies(${target} unveil)
endforeach()
# DICOS end to end: uploads of DICOS files and zips or multipart bodies of them, scanners' reports as alarms, the
# operator report; the files are written with GDCM and byte by byte (tests/io).
find_package(GDCM REQUIRED)
unveil_add_test(unveil_screening_dicos_tests SOURCES screening_dicos_test.cpp
  LIBS unveil_server_test_support gdcmMSFF ZLIB::ZLIB)
target_compile_definitions(unveil_screening_dicos_tests PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
add_dependencies(unveil_screening_dicos_tests unveil)
# Machine alarms: a packed bag's candidates above the alarm score answered like a scanner's, exported as a MACHINE TDR.
unveil_add_test(unveil_machine_alarms_tests SOURCES machine_alarms_test.cpp LIBS unveil_server_test_support)
target_compile_definitions(unveil_machine_alarms_tests PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
add_dependencies(unveil_machine_alarms_tests unveil)
