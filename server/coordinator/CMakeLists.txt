# server/coordinator: the training coordinator (docs/distributed.md). Torch-free.

# What it shares with its clients (the token, TLS, the checkpoint checksum) is rpc/'s.
add_library(noctua_coordinator
  job_spec.cc
  journal.cc
  round_store.cc
  job_store.cc
  services.cc
  coordinator.cc)
target_link_libraries(noctua_coordinator
  PUBLIC noctua_rpc noctua_proto noctua_proto_convert noctua_config noctua_util
  PRIVATE ZLIB::ZLIB)
noctua_target_warnings(noctua_coordinator)
