if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
add_executable(synth_bench synth_bench.cc)
target_link_libraries(synth_bench PRIVATE noctua_synth noctua_data benchmark::benchmark)
noctua_target_warnings(synth_bench)
set_target_properties(synth_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

# The night-hardness table of docs/synth.md without the full client (links only the renderer).
add_executable(synth_check synth_check_main.cc)
target_link_libraries(synth_check PRIVATE noctua_synth noctua_config CLI11::CLI11)
noctua_target_warnings(synth_check)
set_target_properties(synth_check PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
