add_executable(noctua main.cc demo_command.cc data_command.cc synth_command.cc)
target_link_libraries(noctua PRIVATE noctua_config noctua_geometry noctua_data noctua_synth)
noctua_target_warnings(noctua)
if(NOCTUA_WITH_TORCH)
  # Training and evaluation need the networks; the torch-free (sanitizer) build leaves them out.
  target_sources(noctua PRIVATE train_command.cc eval_command.cc)
  target_link_libraries(noctua PRIVATE noctua_train noctua_localize)
  target_compile_definitions(noctua PRIVATE NOCTUA_HAVE_TORCH=1)
endif()

