# Decoding in a child process: the real `unveil decode` against in-process loads, its limits, and a hostile
# stand-in decoder (hostile_decoder) whose replies the server must refuse.
add_executable(unveil_hostile_decoder hostile_decoder.cpp)
target_link_libraries(unveil_hostile_decoder PRIVATE unveil_warnings)
unveil_add_test(unveil_decode_tests SOURCES decode_process_test.cpp LIBS unveil_render ZLIB::ZLIB)
target_compile_definitions(unveil_decode_tests PRIVATE UNVEIL_EXECUTABLE="$<TARGET_FILE:unveil>"
  UNVEIL_HOSTILE_DECODER="$<TARGET_FILE:unveil_hostile_decoder>")
add_dependencies(unveil_decode_tests unveil unveil_hostile_decoder)
