# core/train: training modes, steps, checkpoints. train_options.cc is part of noctua_config
# (torch-free); everything here needs torch.
if(NOCTUA_WITH_TORCH)
  add_library(noctua_train checkpoint.cc module_state.cc)
  target_link_libraries(noctua_train PUBLIC noctua_util ${TORCH_LIBRARIES}
                                     PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB)
  target_include_directories(noctua_train SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  noctua_target_warnings(noctua_train)
endif()
