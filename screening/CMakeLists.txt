# The screening store: bags, leases, decisions and the chained audit trail. No sockets, no Beast, no CUDA, no
# renderer: SQLite, libpq, libcrypto (SHA-256, random tokens) and nlohmann_json, and of protocol/ only the words and
# bounds of screening it stores as the wire states them (protocol/screening_vocabulary.h) and UTC time text
# (protocol/utc_time.h).
find_package(SQLite3 REQUIRED)
find_package(PostgreSQL REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

add_library(unveil_screening STATIC
  types.cpp validation.cpp audit_chain.cpp audit_tables.cpp sql_backend.cpp sql_store.cpp migrations.cpp sqlite_store.cpp
  postgres_store.cpp store_factory.cpp)
target_include_directories(unveil_screening PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(unveil_screening
  PUBLIC unveil_protocol nlohmann_json::nlohmann_json
  PRIVATE SQLite::SQLite3 PostgreSQL::PostgreSQL OpenSSL::Crypto unveil_warnings)
