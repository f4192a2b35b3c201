# unveil_loadgen: drives a running server with concurrent WebSocket sessions or REST render calls (loopback only).
add_executable(unveil_loadgen loadgen_main.cpp loadgen_stats.cpp loadgen_session.cpp loadgen_rest.cpp)
target_include_directories(unveil_loadgen PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(unveil_loadgen PRIVATE unveil_net unveil_protocol nlohmann_json::nlohmann_json unveil_warnings)
