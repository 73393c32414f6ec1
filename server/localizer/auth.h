// The shared-token check of the localizer: with a token configured, every call must carry the
// metadata "authorization: Bearer <token>". Comparison takes the same time whatever the bytes,
// and neither the expected nor the received token is ever logged or echoed.
// Thread-safety: immutable after construction.
#ifndef NOCTUA_SERVER_LOCALIZER_AUTH_H_
#define NOCTUA_SERVER_LOCALIZER_AUTH_H_

#include <string>

#include <grpcpp/server_context.h>

#include "core/util/status.h"

namespace noctua {

class TokenChecker {
 public:
  TokenChecker() = default;  // no token: every call passes
  explicit TokenChecker(std::string token) : token_(std::move(token)) {}

  // Reads a token file: its content with surrounding whitespace removed. INVALID_ARGUMENT
  // naming the flag when it is empty or unreadable (the token itself is never in a message).
  static StatusOr<TokenChecker> FromFile(const std::string& path);

  bool enabled() const { return !token_.empty(); }
  // UNAUTHENTICATED unless the call carries the token (always OK without one).
  Status Check(const grpc::CallbackServerContext& context) const;

 private:
  std::string token_;
};

// Constant-time equality of two strings (time depends on the lengths only).
bool ConstantTimeEquals(const std::string& a, const std::string& b);

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_AUTH_H_
