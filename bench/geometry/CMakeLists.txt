if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
add_executable(ransac_bench ransac_bench.cc)
target_link_libraries(ransac_bench PRIVATE noctua_geometry benchmark::benchmark)
noctua_target_warnings(ransac_bench)
set_target_properties(ransac_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
