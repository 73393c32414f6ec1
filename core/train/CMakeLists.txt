# core/train: training modes, steps, the training loop. train_options.cc is part of
# noctua_config (torch-free); everything here needs torch. The networks, checkpoints and
# inference it trains through are core/inference's.
if(NOCTUA_WITH_TORCH)
  add_library(noctua_train training_step.cc training_loop.cc local_trainer.cc
              pair_training_model.cc batch_prefetcher.cc figure.cc)
  target_link_libraries(noctua_train
    PUBLIC noctua_inference noctua_models noctua_features noctua_features_torch noctua_data_torch
           noctua_config
    PRIVATE fmt::fmt spdlog::spdlog nlohmann_json::nlohmann_json)
  noctua_target_warnings(noctua_train)
endif()
