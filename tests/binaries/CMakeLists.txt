noctua_add_test(binaries_test
  SOURCES binaries_test.cc
  LIBS noctua_config noctua_proto gRPC::grpc++
  TIMEOUT 300)
target_compile_definitions(binaries_test PRIVATE
  NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua>")
add_dependencies(binaries_test noctua noctua-coordinator noctua-worker noctua-localizer)
