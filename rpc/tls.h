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

struct TlsFlags {
  std::string cert;         // server: PEM certificate chain
  std::string key;          // server: PEM private key
  std::string ca;           // client: PEM roots to trust (enables TLS on the client)
  std::string server_name;  // client: expected name in the server's certificate
  bool system_roots = false;  // client: TLS with the system's roots when no ca is given
};

// --tls-cert/--tls-key on a server; --tls-ca/--tls-server-name on a client (`peer` names
// the server in the help text: "coordinator", "localizer").
void AddServerTlsFlags(CLI::App* app, TlsFlags* flags);
void AddClientTlsFlags(CLI::App* app, TlsFlags* flags, const std::string& peer);

// TLS credentials when cert and key are set, insecure ones when neither is;
// INVALID_ARGUMENT naming the flag when only one is set or a file cannot be read.
StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFlags& tls);

// What a client channel's TLS needs, its files read: the roots as PEM text, or the system's.
struct ClientTls {
  bool enabled = false;
  std::string root_pem;     // empty with enabled: the system's roots
  std::string server_name;  // override of the name checked in the certificate
};
// Reads tls.ca; INVALID_ARGUMENT naming --tls-ca when it cannot be read.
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
