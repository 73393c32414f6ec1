# Distributed service benchmarks (docs/distributed.md, "Performance").
if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
add_executable(dist_coordinator_bench coordinator_bench.cc)
target_link_libraries(dist_coordinator_bench PRIVATE noctua_coordinator benchmark::benchmark)
noctua_target_warnings(dist_coordinator_bench)
set_target_properties(dist_coordinator_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

add_executable(dist_step_bench step_bench.cc)
target_link_libraries(dist_step_bench PRIVATE noctua_coordinator)
target_compile_definitions(dist_step_bench PRIVATE NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua-worker>")
add_dependencies(dist_step_bench noctua-worker)
noctua_target_warnings(dist_step_bench)
set_target_properties(dist_step_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

if(NOCTUA_WITH_TORCH)
  add_executable(dist_allreduce_bench allreduce_bench.cc)
  target_link_libraries(dist_allreduce_bench PRIVATE noctua_worker benchmark::benchmark)
  noctua_target_warnings(dist_allreduce_bench)
  set_target_properties(dist_allreduce_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endif()
