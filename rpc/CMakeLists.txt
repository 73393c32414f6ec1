# rpc/: what every Noctua RPC end shares, below server/, worker/ and client/: the shared
# token and its check, TLS credentials and client channels, and the checkpoint checksum that
# coordinator and workers both compute. Torch-free; includes core/util only.
add_library(noctua_rpc token.cc tls.cc file_crc.cc)
target_link_libraries(noctua_rpc PUBLIC noctua_util gRPC::grpc++ CLI11::CLI11
                                 PRIVATE fmt::fmt ZLIB::ZLIB)
noctua_target_warnings(noctua_rpc)
