# The session library: everything between the wire protocol and the renderer that needs no socket and no command
# line (view state and camera moves, the frame pipeline, picking a lens, the render workers, volumes, the REST
# services, the candidates of every calibrated volume). The server's transport and the command-line tool both
# build on it.
# libsodium: Argon2id for the API tokens (access.cpp).
find_package(PkgConfig REQUIRED)
pkg_check_modules(sodium REQUIRED IMPORTED_TARGET libsodium)

add_library(unveil_session STATIC
  view_conversion.cpp
  camera_moves.cpp
  lens_select.cpp
  session_controller.cpp
  lens_path_service.cpp
  frame_pipeline.cpp
  render_service.cpp
  client_quota.cpp
  volume_memory.cpp
  session_runner.cpp
  volume_registry.cpp
  backend_selection.cpp
  volume_setup.cpp
  session_hub.cpp
  metrics.cpp
  access.cpp
  token_file.cpp
  scan_content.cpp
  services.cpp
  screening_conversion.cpp
  screening_terms.cpp
  audit_writer.cpp
  screening_reports.cpp
  scanner_reports.cpp
  screening_intake.cpp
  bag_residency.cpp
  tip_score.cpp
  screening_service.cpp
  screening_replay.cpp
  bag_viewing.cpp
  bag_candidates.cpp
  screening_session.cpp)
target_include_directories(unveil_session PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(unveil_session PRIVATE UNVEIL_VERSION="${PROJECT_VERSION}")
target_link_libraries(unveil_session
  PUBLIC unveil_render unveil_protocol unveil_screening spdlog::spdlog nlohmann_json::nlohmann_json Threads::Threads
  PRIVATE unveil_warnings PkgConfig::sodium)
