# learning_curve (docs/results.md): training on a few pairs, followed by how well the same
# inference path localizes them and held-out pairs.
if(NOCTUA_WITH_TORCH)
  noctua_add_bench(learning_curve SOURCES learning_curve.cc
                   LIBS noctua_train noctua_config CLI11::CLI11 nlohmann_json::nlohmann_json)
  # prefetch_bench (docs/training.md, "The training loop"): seconds per step with and without
  # the loop's read-ahead of the next micro-batch.
  noctua_add_bench(prefetch_bench SOURCES prefetch_bench.cc
                   LIBS noctua_train noctua_config CLI11::CLI11 nlohmann_json::nlohmann_json)
endif()
