# core/localize: image pair -> pose, for every method (the one pipeline the CLI, the
# localizer service and evaluation use).
if(NOCTUA_WITH_TORCH)
  add_library(noctua_localize
    localizer.cc
    classical_localizer.cc
    learned_localizer.cc
    create_localizer.cc
    evaluation.cc)
  target_link_libraries(noctua_localize
    PUBLIC noctua_data noctua_geometry noctua_config noctua_features
    PRIVATE noctua_train noctua_synth fmt::fmt nlohmann_json::nlohmann_json)
  noctua_target_warnings(noctua_localize)
endif()
