#include "server/localizer/metrics_http.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

namespace noctua {
namespace {

constexpr size_t kMaxRequestBytes = 8192;

void SendAll(int fd, const std::string& data) {
  size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n = ::send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) return;  // timeout or peer gone: nothing more to do for this client
    sent += static_cast<size_t>(n);
  }
}

std::string Response(const char* status, const char* content_type, const std::string& body) {
  return fmt::format(
      "HTTP/1.0 {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{}",
      status, content_type, body.size(), body);
}

}  // namespace

MetricsHttpServer::~MetricsHttpServer() { Stop(); }

Status MetricsHttpServer::Start(const std::string& address, int port) {
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  const std::string host = address == "localhost" ? "127.0.0.1" : address;
  if (port < 0 || port > 65535 || ::inet_pton(AF_INET, host.c_str(), &addr.sin_addr) != 1) {
    return InvalidArgumentError(
        fmt::format("--metrics-address {} / --metrics-port {}: not an IPv4 address and port",
                    address, port));
  }
  listen_fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (listen_fd_ < 0) return UnavailableError(fmt::format("metrics socket: {}", std::strerror(errno)));
  const int one = 1;
  ::setsockopt(listen_fd_, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  if (::bind(listen_fd_, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 ||
      ::listen(listen_fd_, 16) != 0) {
    const std::string err = std::strerror(errno);
    ::close(listen_fd_);
    listen_fd_ = -1;
    return UnavailableError(fmt::format("--metrics-port {}: cannot bind {}: {}", port, host, err));
  }
  socklen_t len = sizeof(addr);
  ::getsockname(listen_fd_, reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.sin_port);
  if (::pipe2(wake_pipe_, O_CLOEXEC) != 0) {
    ::close(listen_fd_);
    listen_fd_ = -1;
    return UnavailableError(fmt::format("metrics pipe: {}", std::strerror(errno)));
  }
  thread_ = std::thread([this] { Serve(); });
  spdlog::info("metrics on http://{}:{}/metrics", host, port_);
  return Status::Ok();
}

void MetricsHttpServer::Stop() {
  if (thread_.joinable()) {
    const char byte = 0;
    [[maybe_unused]] ssize_t n = ::write(wake_pipe_[1], &byte, 1);
    thread_.join();
  }
  for (int* fd : {&listen_fd_, &wake_pipe_[0], &wake_pipe_[1]}) {
    if (*fd >= 0) ::close(*fd);
    *fd = -1;
  }
}

void MetricsHttpServer::Serve() {
  std::vector<Connection> open;
  std::vector<pollfd> fds;
  for (;;) {
    // A full house accepts nothing more: new clients wait in the backlog until a connection
    // is answered or its 2 s are up.
    const short accepting = open.size() < kMaxConnections ? POLLIN : 0;
    fds.assign({{listen_fd_, accepting, 0}, {wake_pipe_[0], POLLIN, 0}});
    const auto now = std::chrono::steady_clock::now();
    int timeout_ms = -1;
    for (const Connection& c : open) {
      fds.push_back({c.fd, POLLIN, 0});
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(c.deadline - now);
      const int ms = static_cast<int>(std::max<int64_t>(0, left.count()) + 1);
      timeout_ms = timeout_ms < 0 ? ms : std::min(timeout_ms, ms);
    }
    if (::poll(fds.data(), fds.size(), timeout_ms) < 0) {
      if (errno == EINTR) continue;
      spdlog::error("metrics: poll: {}", std::strerror(errno));
      break;
    }
    if (fds[1].revents != 0) break;
    // Connections first (their poll entries follow the two fixed ones, in order), then new ones.
    std::vector<Connection> still_open;
    for (size_t i = 0; i < open.size(); ++i) {
      Connection& c = open[i];
      const bool ready = fds[i + 2].revents != 0;
      const bool expired = std::chrono::steady_clock::now() >= c.deadline;
      if ((ready && Advance(&c)) || (!ready && expired)) {
        ::close(c.fd);
      } else {
        still_open.push_back(std::move(c));
      }
    }
    open.swap(still_open);
    if ((fds[0].revents & POLLIN) != 0) Accept(&open);
  }
  for (const Connection& c : open) ::close(c.fd);
}

void MetricsHttpServer::Accept(std::vector<Connection>* open) {
  const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_CLOEXEC | SOCK_NONBLOCK);
  if (fd < 0) return;
  open->push_back({fd, {}, std::chrono::steady_clock::now() + std::chrono::seconds(2)});
}

bool MetricsHttpServer::Advance(Connection* c) {
  char buf[1024];
  for (;;) {
    const ssize_t n = ::recv(c->fd, buf, sizeof(buf), 0);
    if (n > 0) {
      c->request.append(buf, static_cast<size_t>(n));
      if (c->request.size() >= kMaxRequestBytes) break;
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      // The head is complete, or only its first line matters and the client stopped there.
      const bool head = c->request.find("\r\n\r\n") != std::string::npos ||
                        c->request.find("\n\n") != std::string::npos;
      if (!head) return false;  // wait for more
      break;
    }
    if (n < 0 && errno == EINTR) continue;
    break;  // end of stream or an error: answer what arrived (a 400 if nothing usable)
  }
  Answer(*c);
  return true;
}

void MetricsHttpServer::Answer(const Connection& c) {
  // The answer goes out blocking, within what is left of the connection's 2 s: a metrics page
  // fits the socket buffer, so only a client that stops reading waits here.
  const int flags = ::fcntl(c.fd, F_GETFL, 0);
  ::fcntl(c.fd, F_SETFL, flags & ~O_NONBLOCK);
  const auto left = std::chrono::duration_cast<std::chrono::microseconds>(
      c.deadline - std::chrono::steady_clock::now());
  const int64_t us = std::max<int64_t>(1000, left.count());
  timeval timeout{static_cast<time_t>(us / 1000000), static_cast<suseconds_t>(us % 1000000)};
  ::setsockopt(c.fd, SOL_SOCKET, SO_SNDTIMEO, &timeout, sizeof(timeout));
  const std::string& request = c.request;
  const size_t eol = request.find_first_of("\r\n");
  if (eol == std::string::npos) {
    SendAll(c.fd, Response("400 Bad Request", "text/plain", "bad request\n"));
    return;
  }
  const std::string line = request.substr(0, eol);
  const size_t sp1 = line.find(' ');
  const size_t sp2 = sp1 == std::string::npos ? std::string::npos : line.find(' ', sp1 + 1);
  const std::string method = line.substr(0, sp1);
  const std::string path =
      sp1 == std::string::npos ? "" : line.substr(sp1 + 1, sp2 == std::string::npos ? std::string::npos : sp2 - sp1 - 1);
  if (method != "GET" && method != "HEAD") {
    SendAll(c.fd, Response("405 Method Not Allowed", "text/plain", "only GET\n"));
    return;
  }
  if (path != "/metrics" && path.rfind("/metrics?", 0) != 0) {
    SendAll(c.fd, Response("404 Not Found", "text/plain", "try /metrics\n"));
    return;
  }
  std::string body = render_();
  std::string response = Response("200 OK", "text/plain; version=0.0.4; charset=utf-8", body);
  if (method == "HEAD") response.resize(response.size() - body.size());
  SendAll(c.fd, response);
}

}  // namespace noctua
