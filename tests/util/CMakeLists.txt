noctua_add_test(util_test
  SOURCES status_test.cc json_fields_test.cc files_test.cc config_test.cc cancellation_test.cc
  LIBS noctua_config noctua_util)
