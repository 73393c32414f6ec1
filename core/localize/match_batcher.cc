#include "core/localize/match_batcher.h"

#include <algorithm>
#include <chrono>
#include <exception>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <fmt/format.h>

#include "core/util/fields.h"

namespace noctua {
namespace {

// Every field of a RansacOptions as text (doubles in their shortest exact form), so that
// requests are batched only under identical options, whatever fields the struct grows.
class KeyWriter final : public FieldVisitor {
 public:
  void Field(std::string_view name, bool& v, std::string_view) override { Add(name, v); }
  void Field(std::string_view name, int& v, std::string_view) override { Add(name, v); }
  void Field(std::string_view name, int64_t& v, std::string_view) override { Add(name, v); }
  void Field(std::string_view name, double& v, std::string_view) override { Add(name, v); }
  void Field(std::string_view name, std::string& v, std::string_view) override { Add(name, v); }
  void Field(std::string_view name, std::vector<double>& v, std::string_view) override {
    Add(name, fmt::format("{}", fmt::join(v, ",")));
  }
  void Field(std::string_view name, std::vector<int>& v, std::string_view) override {
    Add(name, fmt::format("{}", fmt::join(v, ",")));
  }
  void Section(std::string_view name, std::string_view,
               const std::function<void(FieldVisitor&)>& visit) override {
    key_ += fmt::format("{}{{", name);
    visit(*this);
    key_ += "}";
  }
  std::string Take() { return std::move(key_); }

 private:
  template <typename T>
  void Add(std::string_view name, const T& v) {
    key_ += fmt::format("{}={};", name, v);
  }
  std::string key_;
};

std::string OptionsKey(RansacOptions options) {
  KeyWriter w;
  options.VisitFields(w);
  return w.Take();
}

}  // namespace

// One caller's pair, on its stack while it waits.
struct MatchBatcher::Pending {
  const PreparedFrame* source;
  const PreparedFrame* target;
  RansacOptions ransac;
  std::string key;  // OptionsKey(ransac)
  std::optional<StatusOr<LocalizationResult>> result;  // set under mu_, then done is notified
  std::condition_variable done;
};

MatchBatcher::MatchBatcher(const Localizer* localizer, MatchBatcherOptions options)
    : localizer_(localizer), options_(options) {
  thread_ = std::thread([this] { Run(); });
}

MatchBatcher::~MatchBatcher() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopping_ = true;
  }
  arrived_.notify_all();
  thread_.join();
}

StatusOr<LocalizationResult> MatchBatcher::Match(const PreparedFrame& source,
                                                 const PreparedFrame& target,
                                                 const RansacOptions& ransac) {
  Pending p{&source, &target, ransac, OptionsKey(ransac), std::nullopt, {}};
  std::unique_lock<std::mutex> lock(mu_);
  if (stopping_) return UnavailableError("the match batcher is shutting down");
  queue_.push_back(&p);
  arrived_.notify_all();
  p.done.wait(lock, [&] { return p.result.has_value(); });
  return std::move(*p.result);
}

MatchBatcher::Stats MatchBatcher::stats() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stats_;
}

int MatchBatcher::queued() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int>(queue_.size());
}

void MatchBatcher::Run() {
  const size_t max_batch = static_cast<size_t>(std::max(1, options_.max_batch));
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    arrived_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
    if (queue_.empty()) return;  // stopping, and every queued call has been answered
    if (options_.max_wait_us > 0 && queue_.size() < max_batch && !stopping_) {
      const auto until =
          std::chrono::steady_clock::now() + std::chrono::microseconds(options_.max_wait_us);
      arrived_.wait_until(lock, until, [&] { return stopping_ || queue_.size() >= max_batch; });
    }
    // The oldest request and those queued after it under the same options, oldest first.
    std::vector<Pending*> batch;
    const std::string key = queue_.front()->key;
    for (auto it = queue_.begin(); it != queue_.end() && batch.size() < max_batch;) {
      if ((*it)->key == key) {
        batch.push_back(*it);
        it = queue_.erase(it);
      } else {
        ++it;
      }
    }
    lock.unlock();
    std::vector<Localizer::PairRef> pairs;
    pairs.reserve(batch.size());
    for (const Pending* p : batch) pairs.push_back({p->source, p->target});
    std::vector<StatusOr<LocalizationResult>> results;
    try {
      results = localizer_->MatchBatch(pairs, batch.front()->ransac);
    } catch (const std::exception& e) {  // a waiting caller must get an answer, never a hang
      results.assign(batch.size(), InternalError(fmt::format("MatchBatch threw: {}", e.what())));
    }
    lock.lock();
    ++stats_.batches;
    stats_.pairs += static_cast<int64_t>(batch.size());
    stats_.largest = std::max(stats_.largest, static_cast<int>(batch.size()));
    for (size_t k = 0; k < batch.size(); ++k) {
      batch[k]->result.emplace(k < results.size()
                                   ? std::move(results[k])
                                   : StatusOr<LocalizationResult>(InternalError(
                                         "MatchBatch returned fewer results than pairs")));
      batch[k]->done.notify_all();
    }
  }
}

}  // namespace noctua
