# learning_curve (docs/results.md): training on a few pairs, followed by how well the same
# inference path localizes them and held-out pairs.
if(NOCTUA_WITH_TORCH)
  add_executable(learning_curve learning_curve.cc)
  target_link_libraries(learning_curve PRIVATE noctua_train noctua_config CLI11::CLI11
                                               nlohmann_json::nlohmann_json)
  noctua_target_warnings(learning_curve)
  set_target_properties(learning_curve PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endif()
# prefetch_bench (docs/training.md, "The training loop"): seconds per step with and without
# the loop's read-ahead of the next micro-batch.
if(NOCTUA_WITH_TORCH)
  add_executable(prefetch_bench prefetch_bench.cc)
  target_link_libraries(prefetch_bench PRIVATE noctua_train noctua_config CLI11::CLI11
                                               nlohmann_json::nlohmann_json)
  noctua_target_warnings(prefetch_bench)
  set_target_properties(prefetch_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)
endif()
