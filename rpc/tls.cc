#include "rpc/tls.h"

#include <fmt/format.h>

#include "core/util/files.h"

namespace noctua {
namespace {

StatusOr<std::string> ReadPem(const std::string& path, const char* flag) {
  StatusOr<std::string> pem = ReadFileToString(path);
  if (!pem.ok()) {
    return InvalidArgumentError(fmt::format("{} {}: cannot read it ({})", flag, path,
                                            StatusCodeName(pem.status().code())));
  }
  return pem;
}

}  // namespace

void AddServerTlsFlags(CLI::App* app, TlsFlags* f) {
  app->add_option("--tls-cert", f->cert, "PEM certificate chain: serve TLS (with --tls-key)");
  app->add_option("--tls-key", f->key, "PEM private key of --tls-cert");
  app->add_option("--tls-client-ca", f->client_ca,
                  "PEM roots of client certificates: accept only callers presenting one they "
                  "signed (mutual TLS; with --tls-cert)");
}

void AddClientTlsFlags(CLI::App* app, TlsFlags* f, const std::string& peer) {
  app->add_option("--tls-ca", f->ca, fmt::format("PEM root certificates: talk TLS to the {}", peer));
  app->add_option("--tls-server-name", f->server_name,
                  fmt::format("Name expected in the {}'s certificate (default: the host)", peer));
  app->add_option("--tls-client-cert", f->client_cert,
                  fmt::format("PEM certificate to present to the {} (mutual TLS; with "
                              "--tls-client-key)",
                              peer));
  app->add_option("--tls-client-key", f->client_key, "PEM private key of --tls-client-cert");
}

StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFlags& tls) {
  if (tls.cert.empty() && tls.key.empty()) {
    if (!tls.client_ca.empty()) {
      return InvalidArgumentError("--tls-client-ca: needs --tls-cert and --tls-key");
    }
    return grpc::InsecureServerCredentials();
  }
  if (tls.cert.empty()) return InvalidArgumentError("--tls-cert: needed with --tls-key");
  if (tls.key.empty()) return InvalidArgumentError("--tls-key: needed with --tls-cert");
  NOCTUA_ASSIGN_OR_RETURN(std::string cert, ReadPem(tls.cert, "--tls-cert"));
  NOCTUA_ASSIGN_OR_RETURN(std::string key, ReadPem(tls.key, "--tls-key"));
  grpc::SslServerCredentialsOptions opts(
      tls.client_ca.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                            : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  opts.pem_key_cert_pairs.push_back({key, cert});
  if (!tls.client_ca.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(opts.pem_root_certs, ReadPem(tls.client_ca, "--tls-client-ca"));
  }
  return grpc::SslServerCredentials(opts);
}

StatusOr<ClientTls> LoadClientTls(const TlsFlags& tls) {
  ClientTls out;
  out.enabled = tls.system_roots || !tls.ca.empty();
  out.server_name = tls.server_name;
  if (!tls.ca.empty()) {
    NOCTUA_ASSIGN_OR_RETURN(out.root_pem, ReadPem(tls.ca, "--tls-ca"));
  }
  if (tls.client_cert.empty() != tls.client_key.empty()) {
    return InvalidArgumentError(tls.client_cert.empty()
                                    ? "--tls-client-cert: needed with --tls-client-key"
                                    : "--tls-client-key: needed with --tls-client-cert");
  }
  if (!tls.client_cert.empty()) {
    if (!out.enabled) {
      return InvalidArgumentError("--tls-client-cert: needs TLS (--tls-ca or --tls)");
    }
    NOCTUA_ASSIGN_OR_RETURN(out.cert_chain_pem, ReadPem(tls.client_cert, "--tls-client-cert"));
    NOCTUA_ASSIGN_OR_RETURN(out.private_key_pem, ReadPem(tls.client_key, "--tls-client-key"));
  }
  return out;
}

std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address, const ClientTls& tls,
                                           const ChannelOptions& options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(options.max_receive_bytes);
  args.SetMaxSendMessageSize(options.max_send_bytes);
  if (options.fast_reconnect) {
    // GRPC_ARG_MIN_RECONNECT_BACKOFF_MS stays at its default: gRPC uses it as the connect
    // timeout, and a short one fails handshakes on a loaded machine.
    args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
    args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
    // A restarted server may come back at another address under the same name.
    args.SetInt(GRPC_ARG_DNS_MIN_TIME_BETWEEN_RESOLUTIONS_MS, 500);
  }
  if (!tls.enabled) {
    return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
  }
  grpc::SslCredentialsOptions opts;
  opts.pem_root_certs = tls.root_pem;
  opts.pem_cert_chain = tls.cert_chain_pem;
  opts.pem_private_key = tls.private_key_pem;
  if (!tls.server_name.empty()) args.SetSslTargetNameOverride(tls.server_name);
  return grpc::CreateCustomChannel(address, grpc::SslCredentials(opts), args);
}

StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address,
                                                     const TlsFlags& tls,
                                                     const ChannelOptions& options) {
  NOCTUA_ASSIGN_OR_RETURN(ClientTls t, LoadClientTls(tls));
  return MakeChannel(address, t, options);
}

}  // namespace noctua
