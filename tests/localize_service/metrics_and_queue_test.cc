// The Prometheus text rendering (checked against counts computed here), the HTTP/1.0 metrics
// endpoint over a real socket, and the bounded work queue (capacity, all-or-none batches,
// draining on Stop).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "server/localizer/metrics.h"
#include "server/localizer/metrics_http.h"
#include "server/localizer/work_queue.h"

namespace noctua {
namespace {

TEST(MetricsTest, LabelsAreEscaped) {
  EXPECT_EQ(RenderLabels({}), "");
  EXPECT_EQ(RenderLabels({{"a", "x"}, {"b", "say \"hi\"\\\n"}}),
            "{a=\"x\",b=\"say \\\"hi\\\"\\\\\\n\"}");
}

TEST(MetricsTest, CountersGaugesAndHistogramsRenderInTheTextFormat) {
  MetricsRegistry m;
  m.DeclareCounter("requests_total", "Requests.");
  m.DeclareGauge("temperature", "A gauge.");
  m.DeclareHistogram("latency_seconds", "Latency.", {0.01, 0.1, 1});
  int depth = 7;
  m.DeclareGaugeCallback("depth", "Read when rendering.", [&] { return depth; });
  m.Increment("requests_total", {{"code", "OK"}});
  m.Increment("requests_total", {{"code", "OK"}}, 2);
  m.Increment("requests_total", {{"code", "INVALID_ARGUMENT"}});
  m.Increment("undeclared_total");  // ignored
  m.Set("temperature", {}, 21.5);
  const double values[] = {0.005, 0.01, 0.05, 0.5, 0.7, 3};
  double sum = 0;
  for (double v : values) {
    m.Observe("latency_seconds", {{"rpc", "X"}}, v);
    sum += v;
  }
  depth = 9;
  const std::string text = m.RenderPrometheus();
  // Counted here: le=0.01 holds 0.005 and 0.01 (upper bounds are inclusive), le=0.1 adds 0.05,
  // le=1 adds 0.5 and 0.7, +Inf adds 3.
  const std::string expected =
      "# HELP requests_total Requests.\n"
      "# TYPE requests_total counter\n"
      "requests_total{code=\"INVALID_ARGUMENT\"} 1\n"
      "requests_total{code=\"OK\"} 3\n"
      "# HELP temperature A gauge.\n"
      "# TYPE temperature gauge\n"
      "temperature 21.5\n"
      "# HELP latency_seconds Latency.\n"
      "# TYPE latency_seconds histogram\n"
      "latency_seconds_bucket{rpc=\"X\",le=\"0.01\"} 2\n"
      "latency_seconds_bucket{rpc=\"X\",le=\"0.1\"} 3\n"
      "latency_seconds_bucket{rpc=\"X\",le=\"1\"} 5\n"
      "latency_seconds_bucket{rpc=\"X\",le=\"+Inf\"} 6\n"
      "latency_seconds_sum{rpc=\"X\"} " + fmt::format("{}", sum) + "\n"
      "latency_seconds_count{rpc=\"X\"} 6\n"
      "# HELP depth Read when rendering.\n"
      "# TYPE depth gauge\n"
      "depth 9\n";
  EXPECT_EQ(text, expected);
  EXPECT_EQ(m.Value("requests_total", {{"code", "OK"}}), 3);
  EXPECT_EQ(m.Value("latency_seconds", {{"rpc", "X"}}), 6);
  EXPECT_EQ(m.Value("depth"), 9);
  m.Clear("requests_total");
  EXPECT_EQ(m.Value("requests_total", {{"code", "OK"}}), 0);
}

std::string HttpGet(int port, const std::string& request) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  ::inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0) {
    ::close(fd);
    return "";
  }
  ::send(fd, request.data(), request.size(), 0);
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = ::recv(fd, buf, sizeof(buf), 0)) > 0) out.append(buf, static_cast<size_t>(n));
  ::close(fd);
  return out;
}

TEST(MetricsHttpTest, ServesTheTextOnGetMetrics) {
  MetricsRegistry m;
  m.DeclareCounter("hits_total", "Hits.");
  m.Increment("hits_total", {}, 42);
  MetricsHttpServer server([&m] { return m.RenderPrometheus(); });
  ASSERT_TRUE(server.Start("127.0.0.1", 0).ok());
  ASSERT_GT(server.port(), 0);
  const std::string body = m.RenderPrometheus();
  const std::string r = HttpGet(server.port(), "GET /metrics HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(r.rfind("HTTP/1.0 200 OK\r\n", 0), 0u) << r;
  EXPECT_NE(r.find("Content-Type: text/plain; version=0.0.4"), std::string::npos);
  EXPECT_NE(r.find("Content-Length: " + std::to_string(body.size()) + "\r\n"), std::string::npos);
  EXPECT_EQ(r.substr(r.find("\r\n\r\n") + 4), body);
  EXPECT_NE(body.find("hits_total 42\n"), std::string::npos);
  EXPECT_EQ(HttpGet(server.port(), "GET /other HTTP/1.0\r\n\r\n").rfind("HTTP/1.0 404", 0), 0u);
  EXPECT_EQ(HttpGet(server.port(), "POST /metrics HTTP/1.0\r\n\r\n").rfind("HTTP/1.0 405", 0), 0u);
  // Silent and slow clients delay nobody: while ten connections sit open sending nothing and
  // one has sent half a request line, a scrape is answered, and those connections are still
  // open (not served one after another); each is closed once its 2 s have passed.
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(server.port()));
  ::inet_pton(AF_INET, "127.0.0.1", &addr.sin_addr);
  auto connect_one = [&addr] {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    EXPECT_EQ(::connect(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)), 0);
    return fd;
  };
  // 1: still open, nothing received; 0: closed by the server; -1: it sent something.
  auto state = [](int fd) {
    char c;
    const ssize_t n = ::recv(fd, &c, 1, MSG_DONTWAIT);
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return 1;
    return n == 0 ? 0 : -1;
  };
  std::vector<int> idle;
  for (int i = 0; i < 10; ++i) idle.push_back(connect_one());
  const int slow = connect_one();
  ASSERT_EQ(::send(slow, "GET /met", 8, 0), 8);
  EXPECT_EQ(HttpGet(server.port(), "GET /metrics HTTP/1.0\r\n\r\n").rfind("HTTP/1.0 200", 0), 0u);
  // Served one after another, each of them would have been timed out and closed by now.
  for (int fd : idle) EXPECT_EQ(state(fd), 1);
  EXPECT_EQ(state(slow), 1);
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));
  for (int fd : idle) EXPECT_EQ(state(fd), 0);
  EXPECT_EQ(state(slow), 0);  // its request never completed: dropped without an answer
  for (int fd : idle) ::close(fd);
  ::close(slow);
  // 64 silent connections fill the house: a scrape still gets its answer (at the latest
  // once their 2 s are up; which of the crowd the kernel queues first is its own affair).
  std::vector<int> crowd;
  for (int i = 0; i < 64; ++i) crowd.push_back(connect_one());
  EXPECT_EQ(HttpGet(server.port(), "GET /metrics HTTP/1.0\r\n\r\n").rfind("HTTP/1.0 200", 0), 0u);
  for (int fd : crowd) ::close(fd);
  server.Stop();
  EXPECT_EQ(HttpGet(server.port(), "GET /metrics HTTP/1.0\r\n\r\n"), "");
  MetricsHttpServer bad([] { return std::string(); });
  EXPECT_EQ(bad.Start("not-an-address", 0).code(), StatusCode::kInvalidArgument);
}

TEST(WorkQueueTest, CapacityIsEnforcedAndBatchesAreAllOrNone) {
  std::mutex mu;
  std::condition_variable cv;
  bool release = false;
  std::atomic<int> started{0}, done{0};
  WorkQueue q(1, 2);
  auto blocking = [&] {
    ++started;
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return release; });
    ++done;
  };
  ASSERT_TRUE(q.TrySubmit(blocking));
  while (started.load() == 0) std::this_thread::yield();
  EXPECT_EQ(q.running(), 1);
  EXPECT_TRUE(q.TrySubmit([&] { ++done; }));
  std::vector<WorkQueue::Job> two;
  two.push_back([&] { ++done; });
  two.push_back([&] { ++done; });
  EXPECT_FALSE(q.TrySubmit(two));  // one place left: neither is queued
  EXPECT_EQ(q.queued(), 1);
  EXPECT_TRUE(q.TrySubmit([&] { ++done; }));
  EXPECT_FALSE(q.TrySubmit([&] { ++done; }));
  {
    std::lock_guard<std::mutex> lock(mu);
    release = true;
  }
  cv.notify_all();
  q.Stop();  // runs what was queued
  EXPECT_EQ(done.load(), 3);
  EXPECT_FALSE(q.TrySubmit([&] { ++done; }));
  q.Stop();
}

// Capacity counts jobs that wait, not those an idle worker takes at once; a batch larger
// than capacity + workers is taken whole when nothing waits (issue: a LocalizeBatch of 40 was
// refused on an idle server, and --queue-size 0 refused everything).
TEST(WorkQueueTest, IdleWorkersTakeJobsBeyondTheCapacityAndOversizedBatchesRunWhenNothingWaits) {
  std::mutex mu;
  std::condition_variable cv;
  bool release = false;
  std::atomic<int> started{0}, done{0};
  auto blocking = [&] {
    ++started;
    std::unique_lock<std::mutex> lock(mu);
    cv.wait(lock, [&] { return release; });
    ++done;
  };
  {
    WorkQueue q(2, 0);  // nothing may wait
    ASSERT_TRUE(q.TrySubmit(blocking));
    ASSERT_TRUE(q.TrySubmit(blocking));
    while (started.load() < 2) std::this_thread::yield();
    EXPECT_FALSE(q.TrySubmit([&] { ++done; }));  // both workers busy: it would wait
    {
      std::lock_guard<std::mutex> lock(mu);
      release = true;
    }
    cv.notify_all();
    q.Stop();
    EXPECT_EQ(done.load(), 2);
  }
  release = false;
  started = 0;
  done = 0;
  WorkQueue q(1, 2);
  ASSERT_TRUE(q.TrySubmit(blocking));
  while (started.load() == 0) std::this_thread::yield();
  std::vector<WorkQueue::Job> five;
  for (int i = 0; i < 5; ++i) five.push_back([&] { ++done; });
  EXPECT_TRUE(q.TrySubmit(five));  // 5 > 2 + 1 places: taken, as nothing waits
  EXPECT_EQ(q.queued(), 5);
  std::vector<WorkQueue::Job> again;
  for (int i = 0; i < 5; ++i) again.push_back([&] { ++done; });
  EXPECT_FALSE(q.TrySubmit(again));  // a backlog exists now
  EXPECT_FALSE(q.TrySubmit([&] { ++done; }));  // and it is over the capacity
  {
    std::lock_guard<std::mutex> lock(mu);
    release = true;
  }
  cv.notify_all();
  q.Stop();
  EXPECT_EQ(done.load(), 6);
}

TEST(WorkQueueTest, WorkersRunJobsConcurrently) {
  WorkQueue q(4, 16);
  std::atomic<int> inside{0}, peak{0}, done{0};
  for (int i = 0; i < 8; ++i) {
    ASSERT_TRUE(q.TrySubmit([&] {
      const int now = ++inside;
      int p = peak.load();
      while (now > p && !peak.compare_exchange_weak(p, now)) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
      --inside;
      ++done;
    }));
  }
  q.Stop();
  EXPECT_EQ(done.load(), 8);
  EXPECT_GE(peak.load(), 2);
  EXPECT_LE(peak.load(), 4);
}

}  // namespace
}  // namespace noctua
