if(NOCTUA_WITH_TORCH)
  # The pretrained XFeat row through the served pipeline on rendered day and night pairs
  # (weights from tools/fetch_xfeat.sh, which tools/test.sh runs first).
  noctua_add_test(xfeat_localizer_test
    SOURCES xfeat_localizer_test.cc ${PROJECT_SOURCE_DIR}/tests/support/tiny_dataset.cc
    LIBS noctua_localize noctua_synth noctua_data
    TIMEOUT 300)
endif()
