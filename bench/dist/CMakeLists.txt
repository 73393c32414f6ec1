# Distributed service benchmarks (docs/distributed.md, "Performance").
if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
noctua_add_bench(dist_coordinator_bench SOURCES coordinator_bench.cc
                 LIBS noctua_coordinator benchmark::benchmark)

noctua_add_bench(dist_step_bench SOURCES step_bench.cc LIBS noctua_coordinator)
target_compile_definitions(dist_step_bench PRIVATE NOCTUA_BIN_DIR="$<TARGET_FILE_DIR:noctua-worker>")
add_dependencies(dist_step_bench noctua-worker)

if(NOCTUA_WITH_TORCH)
  noctua_add_bench(dist_allreduce_bench SOURCES allreduce_bench.cc
                   LIBS noctua_worker benchmark::benchmark)
endif()
