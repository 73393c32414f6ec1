#include "server/localizer/auth.h"

#include <fmt/format.h>

#include "core/util/files.h"

namespace noctua {

bool ConstantTimeEquals(const std::string& a, const std::string& b) {
  // Walk the longer string fully so the time does not depend on where they first differ.
  const size_t n = std::max(a.size(), b.size());
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= static_cast<unsigned char>(x ^ y);
  }
  return diff == 0;
}

StatusOr<TokenChecker> TokenChecker::FromFile(const std::string& path) {
  StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) {
    return InvalidArgumentError(fmt::format("--token-file {}: cannot read it ({})", path,
                                            StatusCodeName(text.status().code())));
  }
  std::string token = *text;
  const char* space = " \t\r\n";
  token.erase(0, token.find_first_not_of(space) == std::string::npos
                     ? token.size()
                     : token.find_first_not_of(space));
  const size_t last = token.find_last_not_of(space);
  token.erase(last == std::string::npos ? 0 : last + 1);
  if (token.empty()) {
    return InvalidArgumentError(fmt::format("--token-file {}: the file holds no token", path));
  }
  return TokenChecker(std::move(token));
}

Status TokenChecker::Check(const grpc::CallbackServerContext& context) const {
  if (token_.empty()) return Status::Ok();
  const auto& metadata = context.client_metadata();
  auto it = metadata.find("authorization");
  if (it == metadata.end()) {
    return UnauthenticatedError(
        "missing token: send the metadata 'authorization: Bearer <token>' (--token-file)");
  }
  const std::string value(it->second.data(), it->second.size());
  const std::string prefix = "Bearer ";
  const std::string received = value.rfind(prefix, 0) == 0 ? value.substr(prefix.size()) : "";
  if (!ConstantTimeEquals(received, token_)) {
    return UnauthenticatedError("wrong token in the 'authorization' metadata");
  }
  return Status::Ok();
}

}  // namespace noctua
