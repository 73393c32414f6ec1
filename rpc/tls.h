// TLS for both ends of every Noctua RPC, and the channels clients open: one place that reads
// the PEM files, names the flag a bad one came from, and sets the channel arguments (message
// size, reconnect backoff) that the coordinator's and the localizer's clients share.
// Thread-safety: reentrant.
#ifndef NOCTUA_RPC_TLS_H_
#define NOCTUA_RPC_TLS_H_

#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>

#include "core/util/status.h"

namespace noctua {

// Mutual TLS (the production setting, docs/deploy.md): a server given client_ca accepts only
// callers that present a certificate signed by it, and a client given client_cert/client_key
// presents one; the bearer token of rpc/token.h is still checked on top.
struct TlsFlags {
  std::string cert;         // server: PEM certificate chain
  std::string key;          // server: PEM private key
  std::string client_ca;    // server: PEM roots of the client certificates it requires (mTLS)
  std::string ca;           // client: PEM roots to trust (enables TLS on the client)
  std::string server_name;  // client: expected name in the server's certificate
  bool system_roots = false;  // client: TLS with the system's roots when no ca is given
  std::string client_cert;  // client: PEM certificate chain it presents (mTLS)
  std::string client_key;   // client: PEM private key of client_cert
};

// --tls-cert/--tls-key/--tls-client-ca on a server; --tls-ca/--tls-server-name and
// --tls-client-cert/--tls-client-key on a client (`peer` names the server in the help text:
// "coordinator", "localizer").
void AddServerTlsFlags(CLI::App* app, TlsFlags* flags);
void AddClientTlsFlags(CLI::App* app, TlsFlags* flags, const std::string& peer);

// TLS credentials when cert and key are set (requiring and verifying client certificates
// when client_ca is set too), insecure ones when none is; INVALID_ARGUMENT naming the flag
// when only one of cert and key is set, client_ca is set without them, or a file cannot be
// read.
StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFlags& tls);

// What a client channel's TLS needs, its files read: the roots as PEM text, or the system's.
struct ClientTls {
  bool enabled = false;
  std::string root_pem;     // empty with enabled: the system's roots
  std::string server_name;  // override of the name checked in the certificate
  std::string cert_chain_pem;   // mTLS: the client's certificate (empty: none presented)
  std::string private_key_pem;  // mTLS: its key
};
// Reads tls.ca and the client certificate and key; INVALID_ARGUMENT naming the flag when a
// file cannot be read, only one of client_cert and client_key is set, or they are set without
// TLS (no ca and no system roots).
StatusOr<ClientTls> LoadClientTls(const TlsFlags& tls);

struct ChannelOptions {
  int max_receive_bytes = 64 << 20;
  int max_send_bytes = -1;  // unlimited: the server bounds what it accepts
  // Reconnect quickly to a restarted server (gRPC's default backoff grows to 2 min).
  bool fast_reconnect = true;
};

// A channel to `address`, with TLS when tls.enabled.
std::shared_ptr<grpc::Channel> MakeChannel(const std::string& address, const ClientTls& tls,
                                           const ChannelOptions& options = {});
// The same from the flags: TLS when tls.ca is set or tls.system_roots is.
StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address,
                                                     const TlsFlags& tls,
                                                     const ChannelOptions& options = {});

}  // namespace noctua

#endif  // NOCTUA_RPC_TLS_H_
