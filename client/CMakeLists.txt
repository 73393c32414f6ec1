add_executable(noctua main.cc demo_command.cc)
target_link_libraries(noctua PRIVATE noctua_config noctua_geometry)
noctua_target_warnings(noctua)
