add_library(noctua_server_shell grpc_server.cc)
target_link_libraries(noctua_server_shell PUBLIC noctua_util gRPC::grpc++ gRPC::grpc++_reflection
                                                 CLI11::CLI11)
noctua_target_warnings(noctua_server_shell)

add_subdirectory(coordinator)

add_executable(noctua-coordinator coordinator_main.cc)
target_link_libraries(noctua-coordinator PRIVATE noctua_server_shell noctua_config noctua_proto
                                                 noctua_coordinator)
noctua_target_warnings(noctua-coordinator)

add_subdirectory(localizer)
add_executable(noctua-localizer localizer_main.cc)
target_link_libraries(noctua-localizer PRIVATE noctua_server_shell noctua_config noctua_proto
                                               noctua_localizer_service)
if(TARGET noctua_localize)
  target_link_libraries(noctua-localizer PRIVATE noctua_localize)
  target_compile_definitions(noctua-localizer PRIVATE NOCTUA_HAVE_LOCALIZE=1)
endif()
noctua_target_warnings(noctua-localizer)
