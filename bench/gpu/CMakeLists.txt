# gpu_check (docs/gpu.md): CPU-vs-device agreement and device speed of the learning pipeline.
# Builds against any libtorch; the memory statistics need a CUDA one.
if(NOCTUA_WITH_TORCH)
  noctua_add_bench(gpu_check SOURCES gpu_check.cc
                   LIBS noctua_train noctua_config CLI11::CLI11 nlohmann_json::nlohmann_json
                       spdlog::spdlog)
  if(TORCH_CUDA_LIBRARIES)
    target_compile_definitions(gpu_check PRIVATE NOCTUA_TORCH_CUDA=1)
  endif()
endif()
