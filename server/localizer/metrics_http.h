// A tiny HTTP/1.0 responder for Prometheus scrapes: `GET /metrics` answers 200 with the text
// that `render` returns (Content-Type text/plain; version=0.0.4); other paths 404, other
// methods 405. One thread polls every open connection (at most kMaxConnections; more wait in
// the listen backlog until one is done) and answers each as soon as its request head is complete, so a slow
// or silent client delays nobody else; each connection has 2 s in all to send a request of at
// most 8 KiB and to take its answer, then it is closed.
// Thread-safety: Start and Stop from one thread; `render` is called on the server's thread.
#ifndef NOCTUA_SERVER_LOCALIZER_METRICS_HTTP_H_
#define NOCTUA_SERVER_LOCALIZER_METRICS_HTTP_H_

#include <atomic>
#include <chrono>
#include <functional>
#include <string>
#include <thread>
#include <vector>

#include "core/util/status.h"

namespace noctua {

class MetricsHttpServer {
 public:
  explicit MetricsHttpServer(std::function<std::string()> render) : render_(std::move(render)) {}
  ~MetricsHttpServer();  // Stop()s

  // Binds `address` (an IPv4 address or "localhost") at `port` (0: any free port) and starts
  // serving. UNAVAILABLE when the port cannot be bound, INVALID_ARGUMENT for a bad address.
  Status Start(const std::string& address, int port);
  int port() const { return port_; }
  // Closes the socket and joins the thread. Idempotent.
  void Stop();

 private:
  struct Connection {
    int fd;
    std::string request;
    std::chrono::steady_clock::time_point deadline;
  };
  static constexpr size_t kMaxConnections = 64;

  void Serve();
  void Accept(std::vector<Connection>* open);
  // Reads what the client sent; true when the connection is done with (answered or dropped).
  bool Advance(Connection* c);
  void Answer(const Connection& c);

  std::function<std::string()> render_;
  int listen_fd_ = -1;
  int wake_pipe_[2] = {-1, -1};
  int port_ = 0;
  std::thread thread_;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_METRICS_HTTP_H_
