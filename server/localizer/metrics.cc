#include "server/localizer/metrics.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace noctua {
namespace {

std::string FormatValue(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  if (v == std::floor(v) && std::fabs(v) < 1e15) return fmt::format("{:.0f}", v);
  return fmt::format("{}", v);
}

// Joins rendered labels "{a="x"}" with one more label: "{a="x",le="0.1"}".
std::string WithLabel(const std::string& rendered, const std::string& name,
                      const std::string& value) {
  const std::string extra = fmt::format("{}=\"{}\"", name, value);
  if (rendered.empty()) return "{" + extra + "}";
  return rendered.substr(0, rendered.size() - 1) + "," + extra + "}";
}

}  // namespace

const std::vector<double>& DefaultLatencyBuckets() {
  static const std::vector<double> buckets = {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1,
                                              0.25,  0.5,    1,     2.5,  5,     10,   30};
  return buckets;
}

std::string RenderLabels(const MetricLabels& labels) {
  if (labels.empty()) return "";
  std::string out = "{";
  for (size_t i = 0; i < labels.size(); ++i) {
    if (i > 0) out += ',';
    out += labels[i].first;
    out += "=\"";
    for (char c : labels[i].second) {
      if (c == '\\') {
        out += "\\\\";
      } else if (c == '"') {
        out += "\\\"";
      } else if (c == '\n') {
        out += "\\n";
      } else {
        out += c;
      }
    }
    out += '"';
  }
  out += '}';
  return out;
}

void MetricsRegistry::Declare(Family family) {
  std::lock_guard<std::mutex> lock(mu_);
  if (index_.count(family.name)) return;
  index_[family.name] = families_.size();
  families_.push_back(std::move(family));
}

void MetricsRegistry::DeclareCounter(const std::string& name, const std::string& help) {
  Family f;
  f.name = name;
  f.help = help;
  f.type = Type::kCounter;
  Declare(std::move(f));
}

void MetricsRegistry::DeclareGauge(const std::string& name, const std::string& help) {
  Family f;
  f.name = name;
  f.help = help;
  f.type = Type::kGauge;
  Declare(std::move(f));
}

void MetricsRegistry::DeclareHistogram(const std::string& name, const std::string& help,
                                       std::vector<double> upper_bounds) {
  std::sort(upper_bounds.begin(), upper_bounds.end());
  Family f;
  f.name = name;
  f.help = help;
  f.type = Type::kHistogram;
  f.bounds = std::move(upper_bounds);
  Declare(std::move(f));
}

void MetricsRegistry::DeclareGaugeCallback(const std::string& name, const std::string& help,
                                           std::function<double()> read) {
  Family f;
  f.name = name;
  f.help = help;
  f.type = Type::kGauge;
  f.read = std::move(read);
  Declare(std::move(f));
}

void MetricsRegistry::DeclareCounterCallback(const std::string& name, const std::string& help,
                                             std::function<double()> read) {
  Family f;
  f.name = name;
  f.help = help;
  f.type = Type::kCounter;
  f.read = std::move(read);
  Declare(std::move(f));
}

MetricsRegistry::Family* MetricsRegistry::Find(const std::string& name) {
  auto it = index_.find(name);
  return it == index_.end() ? nullptr : &families_[it->second];
}

const MetricsRegistry::Family* MetricsRegistry::Find(const std::string& name) const {
  auto it = index_.find(name);
  return it == index_.end() ? nullptr : &families_[it->second];
}

void MetricsRegistry::Increment(const std::string& name, const MetricLabels& labels, double by) {
  std::lock_guard<std::mutex> lock(mu_);
  Family* f = Find(name);
  if (f == nullptr || f->type == Type::kHistogram || f->read) return;
  f->values[RenderLabels(labels)] += by;
}

void MetricsRegistry::Set(const std::string& name, const MetricLabels& labels, double value) {
  std::lock_guard<std::mutex> lock(mu_);
  Family* f = Find(name);
  if (f == nullptr || f->type != Type::kGauge || f->read) return;
  f->values[RenderLabels(labels)] = value;
}

void MetricsRegistry::Observe(const std::string& name, const MetricLabels& labels, double value) {
  std::lock_guard<std::mutex> lock(mu_);
  Family* f = Find(name);
  if (f == nullptr || f->type != Type::kHistogram) return;
  Histogram& h = f->histograms[RenderLabels(labels)];
  if (h.counts.empty()) h.counts.assign(f->bounds.size() + 1, 0);
  const size_t bucket = static_cast<size_t>(
      std::lower_bound(f->bounds.begin(), f->bounds.end(), value) - f->bounds.begin());
  ++h.counts[bucket];
  h.sum += value;
  ++h.count;
}

void MetricsRegistry::Clear(const std::string& name) {
  std::lock_guard<std::mutex> lock(mu_);
  Family* f = Find(name);
  if (f == nullptr) return;
  f->values.clear();
  f->histograms.clear();
}

double MetricsRegistry::Value(const std::string& name, const MetricLabels& labels) const {
  std::function<double()> read;
  {
    std::lock_guard<std::mutex> lock(mu_);
    const Family* f = Find(name);
    if (f == nullptr) return 0;
    const std::string key = RenderLabels(labels);
    if (f->type == Type::kHistogram) {
      auto it = f->histograms.find(key);
      return it == f->histograms.end() ? 0 : static_cast<double>(it->second.count);
    }
    if (!f->read) {
      auto it = f->values.find(key);
      return it == f->values.end() ? 0 : it->second;
    }
    read = f->read;
  }
  return read();  // outside the lock: callbacks may take locks of their own
}

std::string MetricsRegistry::RenderPrometheus() const {
  // Rendered from a copy: callback gauges are read outside the registry lock.
  std::vector<Family> snapshot;
  {
    std::lock_guard<std::mutex> lock(mu_);
    snapshot = families_;
  }
  std::string out;
  for (const Family& f : snapshot) {
    const char* type = f.type == Type::kCounter ? "counter"
                       : f.type == Type::kGauge ? "gauge"
                                                : "histogram";
    out += fmt::format("# HELP {} {}\n# TYPE {} {}\n", f.name, f.help, f.name, type);
    if (f.read) {
      out += fmt::format("{} {}\n", f.name, FormatValue(f.read()));
      continue;
    }
    for (const auto& [labels, value] : f.values) {
      out += fmt::format("{}{} {}\n", f.name, labels, FormatValue(value));
    }
    for (const auto& [labels, h] : f.histograms) {
      uint64_t cumulative = 0;
      for (size_t i = 0; i < f.bounds.size(); ++i) {
        cumulative += h.counts[i];
        out += fmt::format("{}_bucket{} {}\n", f.name, WithLabel(labels, "le", FormatValue(f.bounds[i])),
                           cumulative);
      }
      cumulative += h.counts.back();
      out += fmt::format("{}_bucket{} {}\n", f.name, WithLabel(labels, "le", "+Inf"), cumulative);
      out += fmt::format("{}_sum{} {}\n", f.name, labels, FormatValue(h.sum));
      out += fmt::format("{}_count{} {}\n", f.name, labels, h.count);
    }
  }
  return out;
}

}  // namespace noctua
