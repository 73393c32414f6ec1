#include "rpc/token.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>

#include <fmt/format.h>

#include "core/util/files.h"

namespace noctua {
namespace {

constexpr const char* kAuthKey = "authorization";
constexpr std::string_view kBearer = "Bearer ";

std::string Trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return std::string(s.substr(b, e - b + 1));
}

}  // namespace

StatusOr<std::string> LoadToken(const std::string& path, std::string_view flag) {
  if (path.empty()) {
    const char* env = std::getenv(kTokenEnvVar);
    return env ? Trim(env) : std::string();
  }
  StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) {
    return InvalidArgumentError(fmt::format("{} {}: cannot read it ({})", flag, path,
                                            StatusCodeName(text.status().code())));
  }
  std::string token = Trim(*text);
  if (token.empty()) {
    return InvalidArgumentError(fmt::format("{} {}: the file holds no token", flag, path));
  }
  return token;
}

StatusOr<std::string> GenerateToken() {
  const int fd = ::open("/dev/urandom", O_RDONLY | O_CLOEXEC);
  if (fd < 0) return InternalError("cannot open /dev/urandom");
  unsigned char bytes[32];
  size_t got = 0;
  while (got < sizeof(bytes)) {
    const ssize_t n = ::read(fd, bytes + got, sizeof(bytes) - got);
    if (n <= 0) {
      ::close(fd);
      return InternalError("cannot read /dev/urandom");
    }
    got += static_cast<size_t>(n);
  }
  ::close(fd);
  std::string hex;
  for (unsigned char b : bytes) hex += fmt::format("{:02x}", b);
  return hex;
}

StatusOr<std::string> LoadOrCreateTokenFile(const std::string& path) {
  if (PathExists(path)) return LoadToken(path);
  NOCTUA_ASSIGN_OR_RETURN(std::string token, GenerateToken());
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return InternalError("cannot create " + tmp);
  const std::string line = token + "\n";
  const bool ok = ::write(fd, line.data(), line.size()) == static_cast<ssize_t>(line.size()) &&
                  ::fsync(fd) == 0;
  ::close(fd);
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    return InternalError("cannot write " + path);
  }
  return token;
}

bool ConstantTimeEquals(std::string_view a, std::string_view b) {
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
  if (path.empty()) return InvalidArgumentError("--token-file: no file given");
  NOCTUA_ASSIGN_OR_RETURN(std::string token, LoadToken(path));
  return TokenChecker(std::move(token));
}

void TokenChecker::RecogniseOtherRole(std::string token, std::string role) {
  if (token.empty() || token == token_) return;
  others_.emplace_back(std::move(token), std::move(role));
}

Status TokenChecker::Check(const grpc::ServerContextBase& context) const {
  if (token_.empty()) return Status::Ok();
  const std::string needs = role_.empty() ? "" : fmt::format(" (the {} role's)", role_);
  const auto& md = context.client_metadata();
  auto it = md.find(kAuthKey);
  if (it == md.end()) {
    return UnauthenticatedError(fmt::format(
        "missing token: this service needs the metadata 'authorization: Bearer <token>'{} "
        "(--token-file or $NOCTUA_TOKEN)",
        needs));
  }
  const std::string_view value(it->second.data(), it->second.size());
  const std::string_view received =
      value.substr(0, kBearer.size()) == kBearer ? value.substr(kBearer.size()) : "";
  if (ConstantTimeEquals(received, token_)) return Status::Ok();
  for (const auto& [token, role] : others_) {
    if (ConstantTimeEquals(received, token)) {
      return PermissionDeniedError(
          fmt::format("the {} role's token cannot call this service: it needs the token{}",
                      role, needs));
    }
  }
  return UnauthenticatedError(
      fmt::format("wrong token in the 'authorization' metadata: this service needs the token{}",
                  needs));
}

void AddToken(grpc::ClientContext* context, const std::string& token) {
  if (!token.empty()) context->AddMetadata(kAuthKey, std::string(kBearer) + token);
}

}  // namespace noctua
