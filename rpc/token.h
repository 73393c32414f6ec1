// The shared token that authenticates every Noctua RPC: the coordinator and the workers and
// `noctua job` that call it, noctua-localizer and the clients that call it.
//
// The token travels as "authorization: Bearer <token>" metadata. It is read from a file (or
// the NOCTUA_TOKEN environment variable), compared in constant time, and never logged: error
// messages say that a token is missing or wrong, never what it was. Without TLS the token
// crosses the network in the clear, so use TLS beyond loopback (rpc/tls.h).
// Thread-safety: TokenChecker is immutable after construction; the functions are reentrant.
#ifndef NOCTUA_RPC_TOKEN_H_
#define NOCTUA_RPC_TOKEN_H_

#include <string>
#include <string_view>

#include <grpcpp/client_context.h>
#include <grpcpp/server_context.h>

#include "core/util/status.h"

namespace noctua {

inline constexpr const char* kTokenEnvVar = "NOCTUA_TOKEN";

// The token in `path` (surrounding whitespace trimmed), or, when `path` is empty, in
// $NOCTUA_TOKEN; an empty string when neither is set. INVALID_ARGUMENT naming --token-file
// when the file cannot be read or holds no token.
StatusOr<std::string> LoadToken(const std::string& path);

// 32 random bytes as 64 hex digits, from /dev/urandom.
StatusOr<std::string> GenerateToken();

// Writes a new token to `path` with mode 0600 unless the file exists; returns the token.
StatusOr<std::string> LoadOrCreateTokenFile(const std::string& path);

// Equality whose time depends on the lengths only, not on where the strings first differ.
bool ConstantTimeEquals(std::string_view a, std::string_view b);

class TokenChecker {
 public:
  TokenChecker() = default;  // no token: every call passes
  explicit TokenChecker(std::string token) : token_(std::move(token)) {}
  // The token of a file that must hold one (LoadToken with a path).
  static StatusOr<TokenChecker> FromFile(const std::string& path);

  bool enabled() const { return !token_.empty(); }
  // OK, or UNAUTHENTICATED saying whether the token was missing or wrong. Any server context
  // (the coordinator's synchronous services, the localizer's callback ones).
  Status Check(const grpc::ServerContextBase& context) const;

 private:
  std::string token_;
};

// Adds the token's metadata to a client call (nothing for an empty token).
void AddToken(grpc::ClientContext* context, const std::string& token);

}  // namespace noctua

#endif  // NOCTUA_RPC_TOKEN_H_
