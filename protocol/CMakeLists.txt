# The protocol library: JSON messages, parsing and validation. No Beast, no CUDA, no renderer internals.
file(GLOB UNVEIL_PROTOCOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(unveil_protocol STATIC ${UNVEIL_PROTOCOL_SOURCES})
target_include_directories(unveil_protocol PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(unveil_protocol PUBLIC nlohmann_json::nlohmann_json PRIVATE unveil_warnings)
