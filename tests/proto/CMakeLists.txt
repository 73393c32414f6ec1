noctua_add_test(proto_convert_test
  SOURCES convert_test.cc
  LIBS noctua_proto_convert)
