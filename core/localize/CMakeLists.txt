# core/localize: image pair -> pose, for every method (the one pipeline the CLI, the
# localizer service and evaluation use).
# The Localizer interface and the match batcher are torch-free: the service links them alone.
add_library(noctua_localize_base localizer.cc match_batcher.cc)
target_link_libraries(noctua_localize_base
  PUBLIC noctua_data noctua_geometry noctua_util Threads::Threads
  PRIVATE fmt::fmt)
noctua_target_warnings(noctua_localize_base)

if(NOCTUA_WITH_TORCH)
  add_library(noctua_localize
    sparse_localizer.cc
    classical_localizer.cc
    lightglue_matching.cc
    pretrained_features.cc
    xfeat_localizer.cc
    disk_localizer.cc
    aliked_localizer.cc
    learned_localizer.cc
    create_localizer.cc
    evaluation.cc)
  target_link_libraries(noctua_localize
    PUBLIC noctua_localize_base noctua_data noctua_geometry noctua_config noctua_features
    PRIVATE noctua_inference noctua_models fmt::fmt nlohmann_json::nlohmann_json)
  noctua_target_warnings(noctua_localize)
endif()
