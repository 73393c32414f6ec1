// A tiny HTTP/1.0 responder for Prometheus scrapes: `GET /metrics` answers 200 with the text
// that `render` returns (Content-Type text/plain; version=0.0.4); other paths 404, other
// methods 405. One connection at a time on one thread, each with a 2 s read/write timeout and
// an 8 KiB request limit, so a slow or hostile client cannot hold the thread for long.
// Thread-safety: Start and Stop from one thread; `render` is called on the server's thread.
#ifndef NOCTUA_SERVER_LOCALIZER_METRICS_HTTP_H_
#define NOCTUA_SERVER_LOCALIZER_METRICS_HTTP_H_

#include <atomic>
#include <functional>
#include <string>
#include <thread>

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
  void Serve();
  void HandleConnection(int fd);

  std::function<std::string()> render_;
  int listen_fd_ = -1;
  int wake_pipe_[2] = {-1, -1};
  int port_ = 0;
  std::thread thread_;
};

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_METRICS_HTTP_H_
