if(NOCTUA_WITH_TORCH)
  # The pretrained XFeat and DISK rows through the served pipeline on rendered day and night
  # pairs (weights from tools/fetch_xfeat.sh and tools/fetch_lightglue.sh, which tools/test.sh
  # runs first).
  noctua_add_test(pretrained_localizer_test
    SOURCES pretrained_localizer_test.cc ${PROJECT_SOURCE_DIR}/tests/support/tiny_dataset.cc
    LIBS noctua_localize noctua_models noctua_synth noctua_data
    TIMEOUT 300)
  # Evaluate's per-phase wall times against a localizer of known costs.
  noctua_add_test(evaluation_test
    SOURCES evaluation_test.cc ${PROJECT_SOURCE_DIR}/tests/support/tiny_dataset.cc
    LIBS noctua_localize noctua_synth noctua_data nlohmann_json::nlohmann_json
    TIMEOUT 120)
endif()
