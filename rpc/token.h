// The bearer tokens that authenticate Noctua's RPCs, one per role (docs/distributed.md,
// "Security"): the jobs token opens the coordinator's noctua.v1.Jobs (`noctua job`, `noctua
// train`), the worker token its noctua.v1.Workers (noctua-worker), and noctua-localizer has
// its own (the robots' LocalizePair). A token opens only its role's services, so a robot's
// credential cannot cancel jobs or act as a training worker.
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
#include <utility>
#include <vector>

#include <grpcpp/client_context.h>
#include <grpcpp/server_context.h>

#include "core/util/status.h"

namespace noctua {

inline constexpr const char* kTokenEnvVar = "NOCTUA_TOKEN";

// The token in `path` (surrounding whitespace trimmed), or, when `path` is empty, in
// $NOCTUA_TOKEN; an empty string when neither is set. INVALID_ARGUMENT naming `flag` (the
// option that gave the path) when the file cannot be read or holds no token.
StatusOr<std::string> LoadToken(const std::string& path,
                                std::string_view flag = "--token-file");

// 32 random bytes as 64 hex digits, from /dev/urandom.
StatusOr<std::string> GenerateToken();

// Writes a new token to `path` with mode 0600 unless the file exists; returns the token.
StatusOr<std::string> LoadOrCreateTokenFile(const std::string& path);

// Equality whose time depends on the lengths only, not on where the strings first differ.
bool ConstantTimeEquals(std::string_view a, std::string_view b);

// The credential of one role. `role` names it in messages ("jobs", "worker"; may be empty).
class TokenChecker {
 public:
  TokenChecker() = default;  // no token: every call passes
  explicit TokenChecker(std::string token, std::string role = "")
      : token_(std::move(token)), role_(std::move(role)) {}
  // The token of a file that must hold one (LoadToken with a path).
  static StatusOr<TokenChecker> FromFile(const std::string& path);

  // Makes `token` known as the credential of another role, so that a call carrying it is
  // PERMISSION_DENIED (a known caller of the wrong role) rather than UNAUTHENTICATED. Ignored
  // when empty or equal to this role's own token (one token shared by both roles).
  void RecogniseOtherRole(std::string token, std::string role);

  bool enabled() const { return !token_.empty(); }
  // OK; UNAUTHENTICATED saying whether the token was missing or wrong; PERMISSION_DENIED
  // naming the role whose token it is. Any server context (the coordinator's synchronous
  // services, the localizer's callback ones).
  Status Check(const grpc::ServerContextBase& context) const;

 private:
  std::string token_;
  std::string role_;
  std::vector<std::pair<std::string, std::string>> others_;  // (token, role)
};

// Adds the token's metadata to a client call (nothing for an empty token).
void AddToken(grpc::ClientContext* context, const std::string& token);

}  // namespace noctua

#endif  // NOCTUA_RPC_TOKEN_H_
