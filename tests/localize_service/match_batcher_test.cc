// MatchBatcher on a scripted Localizer: every caller gets the answer to its own pair, batches
// form while the "device" is busy and never exceed max_batch, requests under different RANSAC
// options never share a batch, per-pair errors reach their caller, and a batch that is not
// full waits max_wait_us for company. Torch-free (also run under the sanitizers).
#include <atomic>
#include <chrono>
#include <mutex>
#include <stdexcept>
#include <thread>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "core/localize/match_batcher.h"

namespace noctua {
namespace {

class Frame final : public PreparedFrame {
 public:
  Frame(int id, FrameRole role) : id_(id), role_(role) {}
  FrameRole role() const override { return role_; }
  int width() const override { return 16; }
  int height() const override { return 16; }
  size_t memory_bytes() const override { return 0; }
  int id() const { return id_; }

 private:
  int id_;
  FrameRole role_;
};

// Answers a pair with inliers = 1000 * source id + target id; a pair whose target id is odd
// fails. A hook runs at the start of every MatchBatch (to hold the "device" busy).
class ScriptedLocalizer final : public Localizer {
 public:
  std::string_view method() const override { return "scripted"; }
  const std::string& model_version() const override { return version_; }
  int size_multiple() const override { return 1; }
  StatusOr<std::shared_ptr<const PreparedFrame>> Prepare(const StereoFrame&,
                                                         FrameRole) const override {
    return UnimplementedError("not used");
  }
  StatusOr<LocalizationResult> Match(const PreparedFrame& source, const PreparedFrame& target,
                                     const RansacOptions& ransac) const override {
    return Answer(source, target, ransac);
  }
  std::vector<StatusOr<LocalizationResult>> MatchBatch(
      const std::vector<PairRef>& pairs, const RansacOptions& ransac) const override {
    if (hook) hook();
    {
      std::lock_guard<std::mutex> lock(mu_);
      batch_sizes_.push_back(static_cast<int>(pairs.size()));
    }
    std::vector<StatusOr<LocalizationResult>> out;
    for (const PairRef& p : pairs) out.push_back(Answer(*p.source, *p.target, ransac));
    return out;
  }
  std::vector<int> batch_sizes() const {
    std::lock_guard<std::mutex> lock(mu_);
    return batch_sizes_;
  }

  std::function<void()> hook;

 private:
  StatusOr<LocalizationResult> Answer(const PreparedFrame& source, const PreparedFrame& target,
                                      const RansacOptions& ransac) const {
    const int s = static_cast<const Frame&>(source).id();
    const int t = static_cast<const Frame&>(target).id();
    // The requests of the option test carry their RANSAC seed in the source id's thousands.
    if (s >= 1000 && s / 1000 != ransac.seed) {
      return InternalError(fmt::format("pair {} matched under seed {}", s, ransac.seed));
    }
    if (t % 2 == 1) return NotFoundError(fmt::format("pair {} fails", t));
    LocalizationResult r;
    r.inliers = 1000 * s + t;
    return r;
  }

  std::string version_ = "scripted@test";
  mutable std::mutex mu_;
  mutable std::vector<int> batch_sizes_;
};

void WaitUntil(const std::function<bool()>& done) {
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (!done() && std::chrono::steady_clock::now() < give_up) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

TEST(MatchBatcherTest, CallersGetTheirOwnAnswersInBatchesThatFormWhileTheDeviceIsBusy) {
  ScriptedLocalizer localizer;
  MatchBatcher batcher(&localizer, {4, 0});
  constexpr int kCallers = 9;
  // The first batch holds the "device" until the other eight callers are queued.
  std::atomic<bool> first{true};
  localizer.hook = [&] {
    if (first.exchange(false)) WaitUntil([&] { return batcher.queued() == kCallers - 1; });
  };
  std::vector<Frame> sources, targets;
  for (int i = 0; i < kCallers; ++i) {
    sources.emplace_back(i, FrameRole::kSource);
    targets.emplace_back(2 * i + (i == 5 ? 1 : 0), FrameRole::kTarget);  // caller 5 fails
  }
  std::vector<StatusOr<LocalizationResult>> got(kCallers, InternalError("no answer"));
  std::vector<std::thread> threads;
  threads.emplace_back([&] { got[0] = batcher.Match(sources[0], targets[0], RansacOptions{}); });
  WaitUntil([&] { return !first.load(); });  // caller 0's batch is running
  for (int i = 1; i < kCallers; ++i) {
    threads.emplace_back([&, i] { got[i] = batcher.Match(sources[i], targets[i], RansacOptions{}); });
  }
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < kCallers; ++i) {
    if (i == 5) {
      EXPECT_EQ(got[i].status().code(), StatusCode::kNotFound) << got[i].status();
      continue;
    }
    ASSERT_TRUE(got[i].ok()) << i << ": " << got[i].status();
    EXPECT_EQ(got[i]->inliers, 1000 * i + 2 * i) << "caller " << i << " got another's answer";
  }
  // 1 (alone, the device was free), then the eight queued ones in batches of 4 and 4.
  EXPECT_EQ(localizer.batch_sizes(), (std::vector<int>{1, 4, 4}));
  const MatchBatcher::Stats stats = batcher.stats();
  EXPECT_EQ(stats.batches, 3);
  EXPECT_EQ(stats.pairs, kCallers);
  EXPECT_EQ(stats.largest, 4);
  EXPECT_EQ(batcher.queued(), 0);
}

TEST(MatchBatcherTest, DifferentRansacOptionsNeverShareABatch) {
  ScriptedLocalizer localizer;
  MatchBatcher batcher(&localizer, {8, 0});
  std::atomic<bool> first{true};
  constexpr int kCallers = 7;
  localizer.hook = [&] {
    if (first.exchange(false)) WaitUntil([&] { return batcher.queued() == kCallers - 1; });
  };
  std::vector<Frame> sources, targets;
  std::vector<RansacOptions> options(kCallers);
  for (int i = 0; i < kCallers; ++i) {
    options[i].seed = 1 + i % 2;  // seeds 1 and 2 interleaved
    sources.emplace_back(1000 * static_cast<int>(options[i].seed) + i, FrameRole::kSource);
    targets.emplace_back(0, FrameRole::kTarget);
  }
  std::vector<StatusOr<LocalizationResult>> got(kCallers, InternalError("no answer"));
  std::vector<std::thread> threads;
  threads.emplace_back([&] { got[0] = batcher.Match(sources[0], targets[0], options[0]); });
  WaitUntil([&] { return !first.load(); });
  for (int i = 1; i < kCallers; ++i) {
    threads.emplace_back([&, i] { got[i] = batcher.Match(sources[i], targets[i], options[i]); });
  }
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < kCallers; ++i) {
    ASSERT_TRUE(got[i].ok()) << i << ": " << got[i].status();
    EXPECT_EQ(got[i]->inliers, 1000 * sources[i].id());
  }
  // Caller 0 (seed 1) alone, then the six queued ones as two batches of three, one per seed
  // (which seed goes first depends on which caller queued first).
  EXPECT_EQ(localizer.batch_sizes(), (std::vector<int>{1, 3, 3}));
}

TEST(MatchBatcherTest, ABatchThatIsNotFullWaitsForCompany) {
  ScriptedLocalizer localizer;
  {
    MatchBatcher batcher(&localizer, {4, 60000});  // 60 ms
    Frame s(1, FrameRole::kSource), t(2, FrameRole::kTarget);
    const auto t0 = std::chrono::steady_clock::now();
    StatusOr<LocalizationResult> r = batcher.Match(s, t, RansacOptions{});
    const double waited_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->inliers, 1002);
    EXPECT_GE(waited_ms, 60.0);
    // Two callers inside the window ride together.
    StatusOr<LocalizationResult> a = InternalError("no answer"), b = InternalError("no answer");
    Frame s2(3, FrameRole::kSource), t2(4, FrameRole::kTarget);
    std::thread ta([&] { a = batcher.Match(s, t, RansacOptions{}); });
    WaitUntil([&] { return batcher.queued() == 1; });
    std::thread tb([&] { b = batcher.Match(s2, t2, RansacOptions{}); });
    ta.join();
    tb.join();
    ASSERT_TRUE(a.ok() && b.ok());
    EXPECT_EQ(a->inliers, 1002);
    EXPECT_EQ(b->inliers, 3004);
  }
  EXPECT_EQ(localizer.batch_sizes(), (std::vector<int>{1, 2}));
}

TEST(MatchBatcherTest, AThrowingLocalizerAnswersEveryWaitingCaller) {
  ScriptedLocalizer localizer;
  localizer.hook = [] { throw std::runtime_error("device lost"); };
  MatchBatcher batcher(&localizer, {4, 0});
  Frame s(1, FrameRole::kSource), t(2, FrameRole::kTarget);
  StatusOr<LocalizationResult> r = batcher.Match(s, t, RansacOptions{});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInternal);
  EXPECT_NE(r.status().message().find("device lost"), std::string::npos) << r.status();
}

TEST(MatchBatcherTest, TheBaseMatchBatchMatchesOneByOne) {
  ScriptedLocalizer localizer;
  Frame s(1, FrameRole::kSource), t(2, FrameRole::kTarget), odd(3, FrameRole::kTarget);
  // Localizer::MatchBatch, not the scripted override: pairs one by one through Match.
  const Localizer& base = localizer;
  std::vector<StatusOr<LocalizationResult>> r = base.Localizer::MatchBatch(
      {{&s, &t}, {&s, &odd}, {&s, nullptr}}, RansacOptions{});
  ASSERT_EQ(r.size(), 3u);
  ASSERT_TRUE(r[0].ok());
  EXPECT_EQ(r[0]->inliers, 1002);
  EXPECT_EQ(r[1].status().code(), StatusCode::kNotFound);
  EXPECT_EQ(r[2].status().code(), StatusCode::kInvalidArgument);
  EXPECT_TRUE(localizer.batch_sizes().empty());
}

}  // namespace
}  // namespace noctua
