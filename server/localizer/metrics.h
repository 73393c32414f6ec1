// Request counters, gauges and latency histograms, rendered in the Prometheus text exposition
// format (version 0.0.4): "# HELP", "# TYPE", then one "name{label="value",...} number" line
// per series; histograms as cumulative _bucket{le=...} series with _sum and _count.
// Families are declared once (name, help, type); series are created on first use.
// Thread-safety: every method may be called concurrently.
#ifndef NOCTUA_SERVER_LOCALIZER_METRICS_H_
#define NOCTUA_SERVER_LOCALIZER_METRICS_H_

#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace noctua {

// Label name/value pairs, in the order they are written.
using MetricLabels = std::vector<std::pair<std::string, std::string>>;

// Latency buckets (seconds) from 1 ms to 30 s.
const std::vector<double>& DefaultLatencyBuckets();

class MetricsRegistry {
 public:
  // Declares a family. A second declaration of the same name is ignored.
  void DeclareCounter(const std::string& name, const std::string& help);
  void DeclareGauge(const std::string& name, const std::string& help);
  void DeclareHistogram(const std::string& name, const std::string& help,
                        std::vector<double> upper_bounds = DefaultLatencyBuckets());
  // A gauge whose value is read when rendering (queue depth, cache size).
  void DeclareGaugeCallback(const std::string& name, const std::string& help,
                            std::function<double()> read);
  // A counter kept elsewhere (a cache's eviction count), read when rendering.
  void DeclareCounterCallback(const std::string& name, const std::string& help,
                              std::function<double()> read);

  // Updates a series of a declared family (undeclared names are ignored).
  void Increment(const std::string& name, const MetricLabels& labels = {}, double by = 1.0);
  void Set(const std::string& name, const MetricLabels& labels, double value);
  void Observe(const std::string& name, const MetricLabels& labels, double value);

  // Drops every series of a family (e.g. an info gauge whose labels changed).
  void Clear(const std::string& name);

  // The value of a counter or gauge series (0 when absent); a histogram's count.
  double Value(const std::string& name, const MetricLabels& labels = {}) const;

  // The whole registry in the text format, families in declaration order.
  std::string RenderPrometheus() const;

 private:
  enum class Type { kCounter, kGauge, kHistogram };
  struct Histogram {
    std::vector<uint64_t> counts;  // per bucket (not cumulative), plus +Inf last
    double sum = 0;
    uint64_t count = 0;
  };
  struct Family {
    std::string name, help;
    Type type = Type::kCounter;
    std::vector<double> bounds;               // histograms
    std::function<double()> read;             // callback gauges
    std::map<std::string, double> values;     // rendered labels -> value
    std::map<std::string, Histogram> histograms;
  };
  Family* Find(const std::string& name);
  const Family* Find(const std::string& name) const;
  void Declare(Family family);

  mutable std::mutex mu_;
  std::vector<Family> families_;
  std::map<std::string, size_t> index_;
};

// `{a="x",b="y"}` with the values escaped (backslash, double quote, newline); "" when empty.
std::string RenderLabels(const MetricLabels& labels);

}  // namespace noctua

#endif  // NOCTUA_SERVER_LOCALIZER_METRICS_H_
