# SURF / SIFT / ORB and dense-SURF benchmarks. The scene renderer is the SURF tests' (exact
# geometry), so the benchmark needs the test tree.
if(NOT TARGET noctua_surf_test_scene)
  return()
endif()
if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
noctua_add_bench(surf_bench SOURCES surf_bench.cc
                 LIBS noctua_features noctua_surf_test_scene benchmark::benchmark)
if(NOCTUA_WITH_TORCH)
  target_link_libraries(surf_bench PRIVATE noctua_features_torch)
  target_compile_definitions(surf_bench PRIVATE NOCTUA_SURF_BENCH_TORCH=1)
endif()
