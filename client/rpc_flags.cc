#include "client/rpc_flags.h"

#include <cctype>

#include <fmt/format.h>

#include "core/util/files.h"

namespace noctua {

void AddRpcFlags(CLI::App* cmd, const std::string& server_help, RpcFlags* flags) {
  cmd->add_option("--server", flags->server, server_help);
  cmd->add_option("--token-file", flags->token_file, "File with the server's shared token");
  cmd->add_flag("--tls", flags->tls, "Connect with TLS (system roots unless --tls-ca)");
  cmd->add_option("--tls-ca", flags->tls_ca, "PEM root certificate to trust (implies --tls)");
  cmd->add_option("--tls-server-name", flags->tls_server_name,
                  "Name to check in the server's certificate instead of HOST");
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
  rpc.tls = flags.tls || !flags.tls_ca.empty();
  rpc.tls_server_name = flags.tls_server_name;
  rpc.timeout_s = flags.timeout_s;
  if (!flags.tls_ca.empty()) {
    StatusOr<std::string> pem = ReadFileToString(flags.tls_ca);
    if (!pem.ok()) return pem.status().WithContext("--tls-ca");
    rpc.tls_root_pem = *pem;
  }
  if (!flags.token_file.empty()) {
    StatusOr<std::string> token = ReadFileToString(flags.token_file);
    if (!token.ok()) {
      return InvalidArgumentError(
          fmt::format("--token-file {}: cannot read it", flags.token_file));
    }
    std::string t = *token;
    while (!t.empty() && std::isspace(static_cast<unsigned char>(t.back()))) t.pop_back();
    size_t start = 0;
    while (start < t.size() && std::isspace(static_cast<unsigned char>(t[start]))) ++start;
    rpc.token = t.substr(start);
  }
  return rpc;
}

}  // namespace noctua
