if(NOCTUA_WITH_TORCH)
  noctua_add_test(training_test
    SOURCES training_test.cc pair_training_model_test.cc batch_prefetcher_test.cc
            ${PROJECT_SOURCE_DIR}/tests/support/tiny_dataset.cc
    LIBS noctua_train noctua_localize noctua_synth
    TIMEOUT 600)
endif()
if(NOCTUA_WITH_TORCH)
  # Training on 256 x 192 pairs: minutes of both cores, so it runs alone.
  noctua_add_test(learning_test
    SOURCES learning_test.cc ${PROJECT_SOURCE_DIR}/tests/support/tiny_dataset.cc
    LIBS noctua_train noctua_localize noctua_synth
    TIMEOUT 600 RUN_SERIAL)
endif()
