# SURF / SIFT / ORB and dense-SURF benchmarks. The scene renderer is the SURF tests' (exact
# geometry), so the benchmark needs the test tree.
if(NOT TARGET noctua_surf_test_scene)
  return()
endif()
if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
add_executable(surf_bench surf_bench.cc)
target_link_libraries(surf_bench PRIVATE noctua_features noctua_surf_test_scene benchmark::benchmark)
noctua_target_warnings(surf_bench)
set_target_properties(surf_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
if(NOCTUA_WITH_TORCH)
  target_link_libraries(surf_bench PRIVATE noctua_features_torch)
  target_compile_definitions(surf_bench PRIVATE NOCTUA_SURF_BENCH_TORCH=1)
endif()
