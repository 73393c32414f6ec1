if(NOCTUA_WITH_TORCH)
  noctua_add_test(checkpoint_test SOURCES checkpoint_test.cc LIBS noctua_train)
endif()
