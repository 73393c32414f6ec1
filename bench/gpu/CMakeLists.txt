# gpu_check (docs/gpu.md): CPU-vs-device agreement and device speed of the learning pipeline.
# Builds against any libtorch; the memory statistics need a CUDA one.
if(NOCTUA_WITH_TORCH)
  add_executable(gpu_check gpu_check.cc)
  target_link_libraries(gpu_check PRIVATE noctua_train noctua_config CLI11::CLI11
                                          nlohmann_json::nlohmann_json spdlog::spdlog)
  if(TORCH_CUDA_LIBRARIES)
    target_compile_definitions(gpu_check PRIVATE NOCTUA_TORCH_CUDA=1)
  endif()
  noctua_target_warnings(gpu_check)
  set_target_properties(gpu_check PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endif()
