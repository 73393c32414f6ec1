// Evaluate's per-phase wall times (where an evaluation's time goes, issue 17), checked with a
// localizer whose costs are known: it waits a set time in Prepare and in Match and reports set
// stage timings, so each phase has a lower bound and Match's own share an exact value.
#include <chrono>
#include <map>
#include <memory>
#include <string>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/data/manifest.h"
#include "core/data/utias_layout.h"
#include "core/localize/evaluation.h"
#include "tests/support/tiny_dataset.h"

namespace noctua {
namespace {

constexpr double kPrepareMs = 15;  // waited in every Prepare
constexpr double kMatchMs = 25;    // waited in every Match
// Stage timings the frames and Match report: Match's result carries the frames' own too, as
// LearnedLocalizer's does.
constexpr double kFrameDisparityMs = 6, kFrameNetworksMs = 4, kFrameMatchingMs = 0,
                 kFrameRansacMs = 0;
constexpr double kMatchNetworksMs = 7, kMatchMatchingMs = 3, kMatchRansacMs = 2;

class TimedFrame final : public PreparedFrame {
 public:
  TimedFrame(FrameRole role, int w, int h) : role_(role), w_(w), h_(h) {
    timings_.disparity_ms = kFrameDisparityMs;
    timings_.networks_ms = kFrameNetworksMs;
    timings_.matching_ms = kFrameMatchingMs;
    timings_.ransac_ms = kFrameRansacMs;
  }
  FrameRole role() const override { return role_; }
  int width() const override { return w_; }
  int height() const override { return h_; }
  size_t memory_bytes() const override { return sizeof(*this); }

 private:
  FrameRole role_;
  int w_, h_;
};

class TimedLocalizer final : public Localizer {
 public:
  std::string_view method() const override { return "timed"; }
  const std::string& model_version() const override { return version_; }
  int size_multiple() const override { return 1; }
  StatusOr<std::shared_ptr<const PreparedFrame>> Prepare(const StereoFrame& frame,
                                                         FrameRole role) const override {
    Wait(kPrepareMs);
    ++prepared_[role];
    return std::shared_ptr<const PreparedFrame>(
        std::make_shared<TimedFrame>(role, frame.left.width(), frame.left.height()));
  }
  StatusOr<LocalizationResult> Match(const PreparedFrame& source, const PreparedFrame& target,
                                     const RansacOptions&) const override {
    Wait(kMatchMs);
    LocalizationResult r;  // not localized: the phases are what this test looks at
    r.timings += source.timings();
    r.timings += target.timings();
    r.timings.networks_ms += kMatchNetworksMs;
    r.timings.matching_ms += kMatchMatchingMs;
    r.timings.ransac_ms += kMatchRansacMs;
    return r;
  }
  int prepared(FrameRole role) const { return prepared_[role]; }

 private:
  static void Wait(double ms) {
    std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(ms));
  }
  std::string version_ = "timed@builtin";
  mutable std::map<FrameRole, int> prepared_;
};

TEST(EvaluationTest, ChargesEachPairsTimeToReadingPreparingAndMatching) {
  const testing::TinyDataset& tiny = testing::GetTinyDataset();
  const UtiasDataset dataset = *ReadUtiasDataset(tiny.root);
  const Manifest manifest = *ReadManifest(tiny.manifest);
  ASSERT_GE(manifest.test.size(), 2u);
  TimedLocalizer loc;
  StatusOr<MethodEvaluation> e =
      Evaluate(loc, dataset, manifest.test, tiny.config, EvalOptions{}, nullptr);
  ASSERT_TRUE(e.ok()) << e.status();
  ASSERT_EQ(e->pairs.size(), manifest.test.size());

  // A source keyframe is prepared once (the cache keeps it); its cost goes to its first pair.
  std::map<std::pair<int, int>, int> first_use;
  EvalPhaseMs sum;
  for (size_t i = 0; i < e->pairs.size(); ++i) {
    SCOPED_TRACE(i);
    const EvalPhaseMs& p = e->pairs[i].phases;
    const VertexId& v = manifest.test[i].source;
    const bool miss = first_use.emplace(std::make_pair(v.run, v.pose), static_cast<int>(i)).second;
    EXPECT_GE(p.prepare, (miss ? 2 : 1) * kPrepareMs);
    // The frames' own stages: the live frame's always, the keyframe's on its first use.
    EXPECT_DOUBLE_EQ(p.prepare_disparity, (miss ? 2 : 1) * kFrameDisparityMs);
    EXPECT_DOUBLE_EQ(p.prepare_networks, (miss ? 2 : 1) * kFrameNetworksMs);
    EXPECT_GE(p.match, kMatchMs);
    EXPECT_GT(p.read, 0.0);  // two PNGs a frame
    EXPECT_LE(p.read + p.prepare + p.match, e->pairs[i].ms + 1e-6);
    // Match's own share of each stage: what it added to the frames' timings.
    EXPECT_DOUBLE_EQ(p.match_networks, kMatchNetworksMs);
    EXPECT_DOUBLE_EQ(p.match_matching, kMatchMatchingMs);
    EXPECT_DOUBLE_EQ(p.match_ransac, kMatchRansacMs);
    sum += p;
  }
  EXPECT_EQ(loc.prepared(FrameRole::kSource), static_cast<int>(first_use.size()));
  EXPECT_EQ(loc.prepared(FrameRole::kTarget), static_cast<int>(manifest.test.size()));

  const double n = static_cast<double>(e->pairs.size());
  EXPECT_NEAR(e->mean_phases.prepare, sum.prepare / n, 1e-9);
  EXPECT_NEAR(e->mean_phases.match, sum.match / n, 1e-9);
  EXPECT_NEAR(e->mean_phases.read, sum.read / n, 1e-9);
  EXPECT_NEAR(e->mean_phases.prepare_disparity, sum.prepare_disparity / n, 1e-9);

  // The JSON carries the same figures, per pair and as the method's mean.
  const nlohmann::json j = nlohmann::json::parse(EvaluationsToJson({*e}));
  const nlohmann::json& mean = j.at(0).at("mean_ms_per_pair_by_phase");
  EXPECT_NEAR(mean.at("match").get<double>(), e->mean_phases.match, 1e-9);
  EXPECT_DOUBLE_EQ(mean.at("match_networks").get<double>(), kMatchNetworksMs);
  EXPECT_NEAR(j.at(0).at("pairs").at(0).at("ms_by_phase").at("prepare").get<double>(),
              e->pairs[0].phases.prepare, 1e-9);
  EXPECT_NE(FormatPhases(e->mean_phases).find("RANSAC 2.0"), std::string::npos)
      << FormatPhases(e->mean_phases);
}

}  // namespace
}  // namespace noctua
