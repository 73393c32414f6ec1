if(NOCTUA_WITH_TORCH)
  noctua_add_test(checkpoint_state_test SOURCES checkpoint_test.cc module_state_test.cc
    LIBS noctua_checkpoint)
endif()
