# stereo_bench: StereoSGBM against the ATen block matcher (no Google Benchmark; builds against
# any libtorch, and synchronises CUDA devices where the libtorch has CUDA).
if(NOCTUA_WITH_TORCH)
  add_executable(stereo_bench stereo_bench.cc)
  target_link_libraries(stereo_bench PRIVATE noctua_models noctua_synth noctua_data CLI11::CLI11
                                             nlohmann_json::nlohmann_json fmt::fmt)
  if(TORCH_CUDA_LIBRARIES)
    target_compile_definitions(stereo_bench PRIVATE NOCTUA_TORCH_CUDA=1)
  endif()
  noctua_target_warnings(stereo_bench)
  set_target_properties(stereo_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endif()

if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
add_executable(ransac_bench ransac_bench.cc)
target_link_libraries(ransac_bench PRIVATE noctua_geometry benchmark::benchmark)
noctua_target_warnings(ransac_bench)
set_target_properties(ransac_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
