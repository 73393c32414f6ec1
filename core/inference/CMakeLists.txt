# core/inference: a trained method's networks and the pass from an image pair to a pose, below
# both training (core/train) and localization (core/localize): the localizer service and
# evaluation link this, not the trainer.
if(NOCTUA_WITH_TORCH)
  # Checkpoint files and module/optimiser state: written by training, read by everything.
  add_library(noctua_checkpoint checkpoint.cc module_state.cc)
  target_link_libraries(noctua_checkpoint PUBLIC noctua_util ${TORCH_LIBRARIES}
                                          PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB)
  target_include_directories(noctua_checkpoint SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  noctua_target_warnings(noctua_checkpoint)

  # ModelBundle (a method's networks, from the config or a checkpoint) and InferPairs.
  add_library(noctua_inference model_bundle.cc pair_inference.cc tensor_mat.cc)
  target_link_libraries(noctua_inference
    PUBLIC noctua_checkpoint noctua_models noctua_features noctua_features_torch noctua_config
    PRIVATE fmt::fmt spdlog::spdlog nlohmann_json::nlohmann_json)
  noctua_target_warnings(noctua_inference)
endif()
