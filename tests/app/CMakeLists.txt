# Command-line tool tests: `unveil render`, `unveil pick` and `unveil assist` end to end, through their entry points.
unveil_add_test(unveil_cli_tests SOURCES cli_test.cpp LIBS unveil_app)
unveil_add_test(unveil_health_tests SOURCES health_command_test.cpp LIBS unveil_app)
unveil_add_test(unveil_assist_cli_tests SOURCES assist_command_test.cpp LIBS unveil_app unveil_vector)
