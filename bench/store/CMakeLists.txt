# unveil_store_bench: write latency (claim, decide, audit append; p50/p99) and sustained audit appends per second of
# the screening store on SQLite and on PostgreSQL (a throw-away server started by the benchmark unless one is named).
add_executable(unveil_store_bench store_bench.cpp)
target_link_libraries(unveil_store_bench PRIVATE unveil_screening unveil_temp_postgres unveil_warnings)
