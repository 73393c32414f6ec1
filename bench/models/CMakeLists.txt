# Pretrained-network benchmarks (LightGlue, DISK, ALIKED). Need torch, Google Benchmark and the
# weights of tools/fetch_xfeat.sh and tools/fetch_lightglue.sh at run time.
if(NOT NOCTUA_WITH_TORCH OR NOT TARGET benchmark::benchmark)
  return()
endif()
noctua_add_bench(lightglue_bench SOURCES lightglue_bench.cc LIBS noctua_models benchmark::benchmark)
noctua_add_bench(disk_bench SOURCES disk_bench.cc LIBS noctua_models benchmark::benchmark)
noctua_add_bench(aliked_bench SOURCES aliked_bench.cc LIBS noctua_models benchmark::benchmark)
