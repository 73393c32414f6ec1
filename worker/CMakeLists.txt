add_executable(noctua-worker worker_main.cc)
target_link_libraries(noctua-worker PRIVATE noctua_config gRPC::grpc++)
noctua_target_warnings(noctua-worker)
