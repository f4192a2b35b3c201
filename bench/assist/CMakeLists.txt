# The candidate finder's measurement: labelled bags packed from real scans (unveil_assist_bags) and the detection,
# alarm, time and lens-tour figures on them (unveil_assist_bench), and a screener's cost with and without the tour
# (unveil_screener_cost).
add_library(unveil_assist_bags_lib STATIC assist_bags.cpp tour_share.cpp)
target_link_libraries(unveil_assist_bags_lib PUBLIC unveil_render unveil_session unveil_protocol nlohmann_json::nlohmann_json
                      PRIVATE unveil_warnings)
add_executable(unveil_assist_bags bags_main.cpp)
target_link_libraries(unveil_assist_bags PRIVATE unveil_assist_bags_lib unveil_session unveil_protocol unveil_vector
                      unveil_warnings)
target_compile_definitions(unveil_assist_bags PRIVATE UNVEIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_executable(unveil_assist_bench assist_bench.cpp fit_samples.cpp session_tour.cpp)
target_link_libraries(unveil_assist_bench PRIVATE unveil_assist_bags_lib unveil_session unveil_protocol unveil_render
                      unveil_warnings nlohmann_json::nlohmann_json)
target_compile_definitions(unveil_assist_bench PRIVATE UNVEIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_executable(unveil_screener_cost screener_cost.cpp session_tour.cpp)
target_link_libraries(unveil_screener_cost PRIVATE unveil_assist_bags_lib unveil_session unveil_protocol unveil_render
                      unveil_warnings nlohmann_json::nlohmann_json)
target_compile_definitions(unveil_screener_cost PRIVATE UNVEIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
