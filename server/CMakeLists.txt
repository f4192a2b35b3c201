# The server: the HTTP + WebSocket transport (listener, HTTP and WebSocket sessions, routing, limits) over the
# session library.

# The transport's templates dominate compile time; a build may compile this folder with other flags
# (UNVEIL_TRANSPORT_CXX_FLAGS, top-level CMakeLists.txt).
add_compile_options(${UNVEIL_TRANSPORT_CXX_FLAGS})

# Asio and Beast compiled once here instead of in every translation unit that includes them (build time on small
# machines); everything that uses them links unveil_net.
add_library(unveil_net STATIC net_impl.cpp)
target_compile_definitions(unveil_net PUBLIC BOOST_ASIO_SEPARATE_COMPILATION BOOST_BEAST_SEPARATE_COMPILATION
  BOOST_ASIO_NO_DEPRECATED)
target_link_libraries(unveil_net PUBLIC Boost::headers Boost::system OpenSSL::SSL OpenSSL::Crypto Threads::Threads)

add_library(unveil_server STATIC
  logging.cpp
  access_guard.cpp
  static_files.cpp
  router.cpp
  routes.cpp
  openapi.cpp
  websocket_session.cpp
  http_session.cpp
  listener.cpp
  server.cpp)
target_include_directories(unveil_server PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(unveil_server PRIVATE UNVEIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  UNVEIL_VERSION="${PROJECT_VERSION}")
target_link_libraries(unveil_server
  PUBLIC unveil_session unveil_protocol unveil_net spdlog::spdlog nlohmann_json::nlohmann_json
  PRIVATE unveil_warnings)
