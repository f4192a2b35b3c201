# Protocol tests: JSON guard, view description parsing and round trip, the examples in PROTOCOL.md, escaping, the
# screening messages.
unveil_add_test(unveil_protocol_tests
  SOURCES json_guard_test.cpp view_json_test.cpp protocol_doc_test.cpp text_escape_test.cpp screening_messages_test.cpp
          bag_command_test.cpp multipart_test.cpp
  LIBS unveil_protocol)
