// The shared-token check every Noctua training RPC carries, and TLS credentials for both
// ends. Used by noctua-coordinator (server side) and by noctua-worker and `noctua job`
// (client side); torch-free.
//
// The token travels as "authorization: Bearer <token>" metadata. It is read from a file (or
// the NOCTUA_TOKEN environment variable), compared in constant time, and never logged: error
// messages say that a token is missing or wrong, never what it was. Without TLS the token
// crosses the network in the clear, so use TLS beyond loopback.
// Thread-safety: TokenChecker is immutable after construction; the functions are reentrant.
#ifndef NOCTUA_SERVER_COORDINATOR_RPC_SECURITY_H_
#define NOCTUA_SERVER_COORDINATOR_RPC_SECURITY_H_

#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>

#include "core/util/status.h"

namespace noctua {

inline constexpr const char* kTokenEnvVar = "NOCTUA_TOKEN";

// The token in `path` (surrounding whitespace trimmed), or, when `path` is empty, in
// $NOCTUA_TOKEN; an empty string when neither is set. INVALID_ARGUMENT for an empty file.
StatusOr<std::string> LoadToken(const std::string& path);

// 32 random bytes as 64 hex digits, from /dev/urandom.
StatusOr<std::string> GenerateToken();

// Writes a new token to `path` with mode 0600 unless the file exists; returns the token.
StatusOr<std::string> LoadOrCreateTokenFile(const std::string& path);

class TokenChecker {
 public:
  // An empty token disables the check (every call passes).
  explicit TokenChecker(std::string token) : token_(std::move(token)) {}
  // OK, or UNAUTHENTICATED saying whether the token was missing or wrong.
  Status Check(const grpc::ServerContext& context) const;
  bool enabled() const { return !token_.empty(); }

 private:
  std::string token_;
};

// Adds the token's metadata to a client call (nothing for an empty token).
void AddToken(grpc::ClientContext* context, const std::string& token);

struct TlsFlags {
  std::string cert;         // server: PEM certificate chain
  std::string key;          // server: PEM private key
  std::string ca;           // client: PEM roots to trust (enables TLS on the client)
  std::string server_name;  // client: expected name in the server's certificate
};

// --tls-cert/--tls-key on a server; --tls-ca/--tls-server-name on a client.
void AddServerTlsFlags(CLI::App* app, TlsFlags* flags);
void AddClientTlsFlags(CLI::App* app, TlsFlags* flags);

// TLS credentials when cert and key are set, insecure ones when neither is;
// INVALID_ARGUMENT naming the flag when only one is set or a file cannot be read.
StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFlags& tls);

// A channel to `address`, with TLS when tls.ca is set.
StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address,
                                                     const TlsFlags& tls);

}  // namespace noctua

#endif  // NOCTUA_SERVER_COORDINATOR_RPC_SECURITY_H_
