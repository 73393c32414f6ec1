# core/models: the networks, blocks and losses of the learning pipeline (docs/models.md; the
# paper, Sec. Methodology).
#   noctua_models_base  torch-free: the "models" config section and the method registry
#   noctua_models       torch: TransNet, VGG16 / loss network, FeatNet, matcher, losses,
#                       colourspace baselines
# The SURF sources (core/models/surf*) belong to their own author: add them to noctua_models
# with target_sources(noctua_models PRIVATE ...) below, or give them a target of their own.

add_library(noctua_models_base
  model_options.cc
  method_registry.cc)
target_link_libraries(noctua_models_base PUBLIC noctua_util PRIVATE fmt::fmt)
noctua_target_warnings(noctua_models_base)
# The config tree (core/config/config.h) holds the "models" section.
target_link_libraries(noctua_config PUBLIC noctua_models_base)

if(NOCTUA_WITH_TORCH)
  add_library(noctua_models
    autocast.cc
    device_sync.cc
    device_name.cc
    recompute.cc
    tensor_checks.cc
    tensor_file.cc
    vgg16.cc
    transnet.cc
    perceptual_loss.cc
    feature_ops.cc
    featnet.cc
    soft_matcher.cc
    stereo_points.cc
    pose_losses.cc
    colourspace.cc
    pair_pipeline.cc
    block_matching.cc
    pretrained_weights.cc
    xfeat.cc
    disk.cc
    deform_conv.cc
    aliked.cc
    lightglue.cc)
  target_link_libraries(noctua_models
    PUBLIC noctua_models_base noctua_geometry_torch noctua_geometry noctua_util
           ${TORCH_LIBRARIES}
    PRIVATE fmt::fmt spdlog::spdlog)
  target_include_directories(noctua_models SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  noctua_target_warnings(noctua_models)
endif()
