# The bounded loopback load on noctua-localizer (docs/localization.md, "Benchmark").
add_executable(localize_load_bench localize_load_bench.cc)
target_link_libraries(localize_load_bench PRIVATE noctua_proto noctua_data noctua_util gRPC::grpc++
                                                  CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(localize_load_bench PRIVATE NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua-localizer>")
set_target_properties(localize_load_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
noctua_target_warnings(localize_load_bench)
