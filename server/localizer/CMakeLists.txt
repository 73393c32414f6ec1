# server/localizer: the LocalizePair service of noctua-localizer (issue 6, docs/localization.md).
# Torch-free itself: it serves whatever core Localizer it is given.
add_library(noctua_localizer_service
  work_queue.cc
  metrics.cc
  metrics_http.cc
  model_holder.cc
  keyframe_cache.cc
  localization_service.cc)
target_link_libraries(noctua_localizer_service
  PUBLIC noctua_rpc noctua_localize_base noctua_localization_convert noctua_proto noctua_data noctua_geometry noctua_util
         gRPC::grpc++ Threads::Threads
  PRIVATE fmt::fmt spdlog::spdlog)
noctua_target_warnings(noctua_localizer_service)
