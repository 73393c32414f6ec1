# server/coordinator: the training coordinator (docs/distributed.md). Torch-free.

# What the coordinator shares with its clients (noctua-worker, `noctua job`): the token and
# TLS helpers and the checkpoint checksum.
add_library(noctua_coordinator_client rpc_security.cc file_crc.cc)
target_link_libraries(noctua_coordinator_client PUBLIC noctua_util gRPC::grpc++ CLI11::CLI11
                                                PRIVATE ZLIB::ZLIB)
noctua_target_warnings(noctua_coordinator_client)

add_library(noctua_coordinator
  sharding.cc
  job_spec.cc
  journal.cc
  round_store.cc
  job_store.cc
  services.cc
  coordinator.cc)
target_link_libraries(noctua_coordinator
  PUBLIC noctua_coordinator_client noctua_proto noctua_proto_convert noctua_config noctua_util
  PRIVATE ZLIB::ZLIB)
noctua_target_warnings(noctua_coordinator)
