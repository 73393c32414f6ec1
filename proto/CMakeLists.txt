# proto/: every .proto under proto/ compiles into one library, noctua_proto, with the gRPC
# stubs; proto/convert/ holds the only code where generated types meet core types.

file(GLOB_RECURSE NOCTUA_PROTO_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/noctua/*.proto
     ${CMAKE_CURRENT_SOURCE_DIR}/grpc/*.proto)
set(_gen ${CMAKE_CURRENT_BINARY_DIR}/gen)
file(MAKE_DIRECTORY ${_gen})
set(_srcs)
foreach(_proto ${NOCTUA_PROTO_FILES})
  file(RELATIVE_PATH _rel ${CMAKE_CURRENT_SOURCE_DIR} ${_proto})
  string(REGEX REPLACE "\\.proto$" "" _base ${_rel})
  set(_out ${_gen}/${_base}.pb.cc ${_gen}/${_base}.pb.h ${_gen}/${_base}.grpc.pb.cc
           ${_gen}/${_base}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${_out}
    COMMAND protobuf::protoc
      --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
      --cpp_out=${_gen}
      --grpc_out=${_gen}
      --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
      ${_proto}
    DEPENDS ${_proto} protobuf::protoc
    COMMENT "protoc ${_rel}"
    VERBATIM)
  list(APPEND _srcs ${_gen}/${_base}.pb.cc ${_gen}/${_base}.grpc.pb.cc)
endforeach()

add_library(noctua_proto ${_srcs})
target_include_directories(noctua_proto SYSTEM PUBLIC ${_gen})
target_link_libraries(noctua_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

add_library(noctua_proto_convert convert/status_convert.cc convert/geometry_convert.cc)
target_link_libraries(noctua_proto_convert PUBLIC noctua_proto noctua_geometry noctua_util)
noctua_target_warnings(noctua_proto_convert)

# LocalizePair requests and responses (issue 6): decoding, validation, encoding. Torch-free.
add_library(noctua_localization_convert convert/localization_convert.cc)
target_link_libraries(noctua_localization_convert PUBLIC noctua_proto_convert noctua_data
                                                        noctua_geometry noctua_util)
noctua_target_warnings(noctua_localization_convert)
if(NOCTUA_FUZZ)
  # libFuzzer's coverage on the code it fuzzes only: on every file (CMAKE_CXX_FLAGS) its
  # comparison tracing made the sanitizer build's tests 2-4x slower.
  target_compile_options(noctua_localization_convert PRIVATE -fsanitize=fuzzer-no-link)
endif()
