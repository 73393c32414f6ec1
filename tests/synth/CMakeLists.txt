noctua_add_test(synth_test
  SOURCES
    synth_test_util.cc
    geometry_test.cc
    world_test.cc
    reprojection_test.cc
    dataset_test.cc
    appearance_test.cc
  LIBS noctua_synth noctua_data noctua_config
  TIMEOUT 300)
target_compile_definitions(synth_test PRIVATE NOCTUA_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
noctua_sanitizer_optimize(synth_test)
