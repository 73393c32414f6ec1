add_library(noctua_server_shell grpc_server.cc)
target_link_libraries(noctua_server_shell PUBLIC noctua_util gRPC::grpc++ gRPC::grpc++_reflection
                                                 CLI11::CLI11)
noctua_target_warnings(noctua_server_shell)

add_executable(noctua-coordinator coordinator_main.cc)
target_link_libraries(noctua-coordinator PRIVATE noctua_server_shell noctua_config noctua_proto)
noctua_target_warnings(noctua-coordinator)

add_executable(noctua-localizer localizer_main.cc)
target_link_libraries(noctua-localizer PRIVATE noctua_server_shell noctua_config noctua_proto)
noctua_target_warnings(noctua-localizer)
