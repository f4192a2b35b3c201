# The command-line tool: its subcommands over the session, render and vector libraries.
add_library(unveil_app STATIC volume_source.cpp cli_args.cpp render_commands.cpp rasterize_command.cpp
  streamlines_command.cpp health_command.cpp pack_command.cpp token_command.cpp
  audit_command.cpp tip_command.cpp assist_command.cpp decode_command.cpp store_args.cpp replay_command.cpp)
target_include_directories(unveil_app PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(unveil_app PUBLIC unveil_session unveil_render unveil_protocol unveil_vector unveil_screening PRIVATE unveil_warnings)
# The scenarios find the shared data beside the source tree by default.
target_sources(unveil_app PRIVATE scenarios.cpp scenario_command.cpp)
target_compile_definitions(unveil_app PRIVATE UNVEIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# serve_command.cpp sits in the executable, so that unveil_app builds without the server (UNVEIL_BUILD_SERVER off).
if(UNVEIL_BUILD_SERVER)
  add_executable(unveil main.cpp serve_command.cpp)
  target_link_libraries(unveil PRIVATE unveil_app unveil_server unveil_warnings)
  target_compile_definitions(unveil PRIVATE UNVEIL_HAVE_SERVER=1)
else()
  add_executable(unveil main.cpp)
  target_link_libraries(unveil PRIVATE unveil_app unveil_warnings)
endif()
target_compile_definitions(unveil PRIVATE UNVEIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
