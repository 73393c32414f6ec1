# core/train: training modes, steps, checkpoints. train_options.cc is part of noctua_config
# (torch-free); everything here needs torch.
if(NOCTUA_WITH_TORCH)
  # Checkpoint files and module/optimiser state: used by training, workers and the localizer.
  add_library(noctua_checkpoint checkpoint.cc module_state.cc)
  target_link_libraries(noctua_checkpoint PUBLIC noctua_util ${TORCH_LIBRARIES}
                                          PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB)
  target_include_directories(noctua_checkpoint SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  noctua_target_warnings(noctua_checkpoint)

  # The networks of a method, its training stages and the local training loop.
  add_library(noctua_train model_bundle.cc training_step.cc training_loop.cc pair_inference.cc local_trainer.cc
              pair_training_model.cc batch_prefetcher.cc figure.cc tensor_mat.cc)
  target_link_libraries(noctua_train
    PUBLIC noctua_checkpoint noctua_models noctua_features noctua_features_torch noctua_data_torch
           noctua_config
    PRIVATE fmt::fmt spdlog::spdlog nlohmann_json::nlohmann_json)
  noctua_target_warnings(noctua_train)
endif()
