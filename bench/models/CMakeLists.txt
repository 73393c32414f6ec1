# Pretrained-matcher benchmarks (LightGlue). Need torch, Google Benchmark and the weights of
# tools/fetch_xfeat.sh at run time.
if(NOT NOCTUA_WITH_TORCH OR NOT TARGET benchmark::benchmark)
  return()
endif()
add_executable(lightglue_bench lightglue_bench.cc)
target_link_libraries(lightglue_bench PRIVATE noctua_models benchmark::benchmark)
noctua_target_warnings(lightglue_bench)
set_target_properties(lightglue_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
