#include "server/coordinator/rpc_security.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>

#include <fmt/format.h>

#include "core/util/files.h"

namespace noctua {
namespace {

constexpr const char* kAuthKey = "authorization";
constexpr const char* kBearer = "Bearer ";

std::string Trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

// Constant-time in the length of `expected`: no early exit on the first differing byte.
bool SameSecret(const std::string& expected, std::string_view got) {
  unsigned char diff = expected.size() == got.size() ? 0 : 1;
  for (size_t i = 0; i < expected.size(); ++i) {
    const unsigned char g = i < got.size() ? static_cast<unsigned char>(got[i]) : 0;
    diff |= static_cast<unsigned char>(expected[i]) ^ g;
  }
  return diff == 0;
}

StatusOr<std::string> ReadPem(const std::string& path, const char* flag) {
  StatusOr<std::string> pem = ReadFileToString(path);
  if (!pem.ok()) return InvalidArgumentError(fmt::format("{}: {}", flag, pem.status().message()));
  return pem;
}

}  // namespace

StatusOr<std::string> LoadToken(const std::string& path) {
  if (path.empty()) {
    const char* env = std::getenv(kTokenEnvVar);
    return env ? Trim(env) : std::string();
  }
  StatusOr<std::string> text = ReadFileToString(path);
  if (!text.ok()) return InvalidArgumentError("--token-file: " + text.status().message());
  std::string token = Trim(*text);
  if (token.empty()) return InvalidArgumentError("--token-file: " + path + " is empty");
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

Status TokenChecker::Check(const grpc::ServerContext& context) const {
  if (token_.empty()) return Status::Ok();
  const auto& md = context.client_metadata();
  auto it = md.find(kAuthKey);
  if (it == md.end()) {
    return UnauthenticatedError("this coordinator needs a token (--token-file or $NOCTUA_TOKEN)");
  }
  const std::string_view value(it->second.data(), it->second.size());
  const std::string_view bearer(kBearer);
  if (value.substr(0, bearer.size()) != bearer ||
      !SameSecret(token_, value.substr(bearer.size()))) {
    return UnauthenticatedError("the token does not match this coordinator's");
  }
  return Status::Ok();
}

void AddToken(grpc::ClientContext* context, const std::string& token) {
  if (!token.empty()) context->AddMetadata(kAuthKey, std::string(kBearer) + token);
}

void AddServerTlsFlags(CLI::App* app, TlsFlags* f) {
  app->add_option("--tls-cert", f->cert, "PEM certificate chain: serve TLS (with --tls-key)");
  app->add_option("--tls-key", f->key, "PEM private key for --tls-cert");
}

void AddClientTlsFlags(CLI::App* app, TlsFlags* f) {
  app->add_option("--tls-ca", f->ca, "PEM root certificates: talk TLS to the coordinator");
  app->add_option("--tls-server-name", f->server_name,
                  "Name expected in the coordinator's certificate (default: the host)");
}

StatusOr<std::shared_ptr<grpc::ServerCredentials>> MakeServerCredentials(const TlsFlags& tls) {
  if (tls.cert.empty() && tls.key.empty()) return grpc::InsecureServerCredentials();
  if (tls.cert.empty()) return InvalidArgumentError("--tls-cert: needed with --tls-key");
  if (tls.key.empty()) return InvalidArgumentError("--tls-key: needed with --tls-cert");
  NOCTUA_ASSIGN_OR_RETURN(std::string cert, ReadPem(tls.cert, "--tls-cert"));
  NOCTUA_ASSIGN_OR_RETURN(std::string key, ReadPem(tls.key, "--tls-key"));
  grpc::SslServerCredentialsOptions opts;
  opts.pem_key_cert_pairs.push_back({key, cert});
  return grpc::SslServerCredentials(opts);
}

StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address,
                                                     const TlsFlags& tls) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(64 << 20);
  // Reconnect quickly to a restarted coordinator (gRPC's default backoff grows to 2 min).
  // GRPC_ARG_MIN_RECONNECT_BACKOFF_MS stays at its default: gRPC uses it as the connect
  // timeout, and a short one fails handshakes on a loaded machine.
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  // A restarted coordinator may come back at another address under the same name.
  args.SetInt(GRPC_ARG_DNS_MIN_TIME_BETWEEN_RESOLUTIONS_MS, 500);
  if (tls.ca.empty()) {
    return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
  }
  NOCTUA_ASSIGN_OR_RETURN(std::string roots, ReadPem(tls.ca, "--tls-ca"));
  grpc::SslCredentialsOptions opts;
  opts.pem_root_certs = roots;
  if (!tls.server_name.empty()) args.SetSslTargetNameOverride(tls.server_name);
  return grpc::CreateCustomChannel(address, grpc::SslCredentials(opts), args);
}

}  // namespace noctua
