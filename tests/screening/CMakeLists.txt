# Screening store tests: one suite run against SQLite and against a PostgreSQL server that the tests start
# themselves (Debian's postgresql package); without the server binaries the PostgreSQL cases fail, saying so.
find_package(SQLite3 REQUIRED)
find_package(PostgreSQL REQUIRED)

# The throw-away server, shared with bench/store.
add_library(unveil_temp_postgres STATIC temp_postgres.cpp)
target_include_directories(unveil_temp_postgres PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(unveil_temp_postgres PUBLIC PostgreSQL::PostgreSQL PRIVATE unveil_warnings)

unveil_add_test(unveil_screening_tests
  SOURCES audit_chain_test.cpp store_test_util.cpp store_bags_test.cpp store_lease_test.cpp store_decision_test.cpp
          store_audit_test.cpp store_audit_tables_test.cpp audit_tables_test.cpp store_open_test.cpp
          store_concurrency_test.cpp store_crash_test.cpp store_claim_bag_test.cpp
  LIBS unveil_screening unveil_temp_postgres SQLite::SQLite3)

# The audit commands through the built executable.
unveil_add_test(unveil_audit_command_tests
  SOURCES audit_command_test.cpp store_test_util.cpp
  LIBS unveil_screening unveil_temp_postgres SQLite::SQLite3)
target_compile_definitions(unveil_audit_command_tests PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>")
add_dependencies(unveil_audit_command_tests unveil)
