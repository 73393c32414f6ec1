# The bounded loopback load on noctua-localizer (docs/localization.md, "Benchmark").
noctua_add_bench(localize_load_bench SOURCES localize_load_bench.cc
                 LIBS noctua_proto noctua_data noctua_util gRPC::grpc++ CLI11::CLI11
                     nlohmann_json::nlohmann_json)
target_compile_definitions(localize_load_bench PRIVATE NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua-localizer>")
