add_executable(noctua main.cc demo_command.cc data_command.cc synth_command.cc)
target_link_libraries(noctua PRIVATE noctua_config noctua_geometry noctua_data noctua_synth)
noctua_target_warnings(noctua)
if(NOCTUA_WITH_TORCH)
  # Training and evaluation need the networks; the torch-free (sanitizer) build leaves them out.
  target_sources(noctua PRIVATE train_command.cc eval_command.cc figure_command.cc)
  target_link_libraries(noctua PRIVATE noctua_train noctua_localize)
  target_compile_definitions(noctua PRIVATE NOCTUA_HAVE_TORCH=1)
endif()

# `noctua localize` and RemoteLocalizer, the Localizer over the LocalizePair RPC (issue 6).
add_library(noctua_remote_localizer remote_localizer.cc rpc_flags.cc)
target_link_libraries(noctua_remote_localizer
  PUBLIC noctua_rpc noctua_localization_convert noctua_proto gRPC::grpc++ CLI11::CLI11
  PRIVATE fmt::fmt)
noctua_target_warnings(noctua_remote_localizer)
if(TARGET noctua_localize)
  target_sources(noctua PRIVATE localize_command.cc)
  target_link_libraries(noctua PRIVATE noctua_remote_localizer noctua_localize
                                       nlohmann_json::nlohmann_json)
  target_compile_definitions(noctua PRIVATE NOCTUA_HAVE_LOCALIZE_COMMAND=1)
endif()

# `noctua job submit|status|list|watch|cancel`: the coordinator's Jobs service (issue 5).
target_sources(noctua PRIVATE job_command.cc)
target_link_libraries(noctua PRIVATE noctua_rpc noctua_proto noctua_proto_convert
                                     nlohmann_json::nlohmann_json)
