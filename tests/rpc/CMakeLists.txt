noctua_add_test(rpc_test
  SOURCES token_test.cc tls_test.cc
  LIBS noctua_rpc noctua_util)
