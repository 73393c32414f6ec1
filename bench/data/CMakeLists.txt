if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
noctua_add_bench(data_bench SOURCES data_bench.cc LIBS noctua_data benchmark::benchmark)
if(NOCTUA_WITH_TORCH)
  target_link_libraries(data_bench PRIVATE noctua_data_torch)
  target_compile_definitions(data_bench PRIVATE NOCTUA_DATA_BENCH_LOADER=1)
endif()
