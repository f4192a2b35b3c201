# Server tests: protocol messages and routing without sockets, then the real server on loopback.
unveil_add_test(unveil_server_unit_tests
  SOURCES session_messages_test.cpp rest_messages_test.cpp protocol_doc_server_test.cpp
          router_test.cpp openapi_test.cpp static_files_test.cpp server_test_util.cpp
  LIBS unveil_server)
unveil_add_test(unveil_server_integration_tests
  SOURCES rest_integration_test.cpp session_integration_test.cpp serve_command_test.cpp access_integration_test.cpp
          tls_test.cpp bounded_work_test.cpp test_client.cpp server_test_util.cpp
  LIBS unveil_server)
# serve --scenario: starts the real executable too.
unveil_add_test(unveil_scenario_serve_tests SOURCES scenario_serve_test.cpp test_client.cpp server_test_util.cpp
  LIBS unveil_server)
# The data directory: every format loaded at start, listed with its provenance (real pieces of shared/data).
unveil_add_test(unveil_server_data_tests SOURCES data_dir_test.cpp server_test_util.cpp LIBS unveil_server)
# Screening through the server: in-process with SQLite and PostgreSQL (started by the test), then `unveil serve`
# as a process (kill -9, a damaged store).
unveil_add_test(unveil_screening_server_tests
  SOURCES screening_integration_test.cpp test_client.cpp server_test_util.cpp
  LIBS unveil_server unveil_temp_postgres)
target_compile_definitions(unveil_screening_server_tests PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
add_dependencies(unveil_screening_server_tests unveil)
unveil_add_test(unveil_screening_serve_tests SOURCES screening_serve_test.cpp test_client.cpp server_test_util.cpp
  LIBS unveil_server)
target_compile_definitions(unveil_screening_serve_tests PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
add_dependencies(unveil_screening_serve_tests unveil)
# Every server test decodes volume files with the real `unveil decode` (server_test_util.cpp).
foreach(target unveil_server_unit_tests unveil_server_integration_tests unveil_scenario_serve_tests
        unveil_server_data_tests)
  target_compile_definitions(${target} PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
  add_dependencies(${target} unveil)
endforeach()
