# stereo_bench: StereoSGBM against the ATen block matcher (no Google Benchmark; builds against
# any libtorch, and synchronises CUDA devices where the libtorch has CUDA).
if(NOCTUA_WITH_TORCH)
  noctua_add_bench(stereo_bench SOURCES stereo_bench.cc
                   LIBS noctua_models noctua_synth noctua_data CLI11::CLI11
                       nlohmann_json::nlohmann_json fmt::fmt)
  if(TORCH_CUDA_LIBRARIES)
    target_compile_definitions(stereo_bench PRIVATE NOCTUA_TORCH_CUDA=1)
  endif()
endif()

if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
noctua_add_bench(ransac_bench SOURCES ransac_bench.cc LIBS noctua_geometry benchmark::benchmark)
