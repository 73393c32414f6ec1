// The flags that say how the CLI reaches a noctua-localizer (`noctua localize --server`,
// `noctua eval --server`), in one place so that both commands spell and check them alike.
#ifndef NOCTUA_CLIENT_RPC_FLAGS_H_
#define NOCTUA_CLIENT_RPC_FLAGS_H_

#include <string>

#include <CLI/CLI.hpp>

#include "client/remote_localizer.h"
#include "core/util/status.h"

namespace noctua {

struct RpcFlags {
  std::string server;  // empty: run locally
  std::string token_file;
  bool tls = false;
  std::string tls_ca;
  std::string tls_server_name;
  std::string tls_client_cert, tls_client_key;  // mutual TLS (rpc/tls.h)
  double timeout_s = 120;
  double wait_s = 0;  // how long to wait for a starting server to serve a model
};

// Adds --server, --token-file, --tls, --tls-ca, --tls-server-name, --tls-client-cert,
// --tls-client-key, --timeout and --wait to `cmd`;
// `server_help` describes what --server does for this command. `flags` must outlive `cmd`.
void AddRpcFlags(CLI::App* cmd, const std::string& server_help, RpcFlags* flags);

// The client options of the flags: reads the token file (surrounding white space dropped) and
// the CA file. INVALID_ARGUMENT naming the flag when a file cannot be read.
StatusOr<RpcClientOptions> ToRpcClientOptions(const RpcFlags& flags);

}  // namespace noctua

#endif  // NOCTUA_CLIENT_RPC_FLAGS_H_
