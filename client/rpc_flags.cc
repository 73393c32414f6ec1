#include "client/rpc_flags.h"

#include "rpc/tls.h"
#include "rpc/token.h"

namespace noctua {

void AddRpcFlags(CLI::App* cmd, const std::string& server_help, RpcFlags* flags) {
  cmd->add_option("--server", flags->server, server_help);
  cmd->add_option("--token-file", flags->token_file, "File with the localizer's token (its --token-file)");
  cmd->add_flag("--tls", flags->tls, "Connect with TLS (system roots unless --tls-ca)");
  cmd->add_option("--tls-ca", flags->tls_ca, "PEM root certificate to trust (implies --tls)");
  cmd->add_option("--tls-server-name", flags->tls_server_name,
                  "Name to check in the server's certificate instead of HOST");
  cmd->add_option("--tls-client-cert", flags->tls_client_cert,
                  "PEM certificate to present to the server (mutual TLS; with --tls-client-key)");
  cmd->add_option("--tls-client-key", flags->tls_client_key,
                  "PEM private key of --tls-client-cert");
  cmd->add_option("--timeout", flags->timeout_s, "Deadline of each RPC (seconds)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--wait", flags->wait_s,
                  "Seconds to wait for a starting server to serve a model (0: fail at once)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
}

StatusOr<RpcClientOptions> ToRpcClientOptions(const RpcFlags& flags) {
  RpcClientOptions rpc;
  rpc.server = flags.server;
  rpc.timeout_s = flags.timeout_s;
  TlsFlags tls;
  tls.ca = flags.tls_ca;
  tls.system_roots = flags.tls;
  tls.server_name = flags.tls_server_name;
  tls.client_cert = flags.tls_client_cert;
  tls.client_key = flags.tls_client_key;
  NOCTUA_ASSIGN_OR_RETURN(rpc.tls, LoadClientTls(tls));
  // Without --token-file, $NOCTUA_TOKEN (as the coordinator's clients do).
  NOCTUA_ASSIGN_OR_RETURN(rpc.token, LoadToken(flags.token_file));
  return rpc;
}

}  // namespace noctua
