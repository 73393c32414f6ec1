#include "core/data/samples.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <set>

#include "core/data/manifest.h"
#include "core/data/pose_graph.h"
#include "core/data/sha256.h"
#include "core/util/files.h"
#include "tests/data/test_dataset.h"

namespace noctua {
namespace {

using testing_data::MakeTempDir;
using testing_data::TestDataset;
using testing_data::TestDatasetOptions;
using testing_data::WriteTestDataset;

TEST(Sha256Test, KnownVectors) {
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  Sha256 h;  // a million 'a' fed in uneven pieces
  const std::string chunk(997, 'a');
  size_t left = 1000000;
  while (left > 0) {
    const size_t n = std::min(left, chunk.size());
    h.Update(chunk.data(), n);
    left -= n;
  }
  EXPECT_EQ(h.FinishHex(), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

class SamplesTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new std::string(MakeTempDir("samples"));
    TestDatasetOptions o;
    o.runs = 7;
    o.frames = 30;
    o.width = 32;
    o.height = 16;
    o.depth = false;
    world_ = new TestDataset(WriteTestDataset(*root_, o));
    StatusOr<UtiasDataset> ds = ReadUtiasDataset(*root_);
    ASSERT_TRUE(ds.ok()) << ds.status();
    dataset_ = new UtiasDataset(*ds);
    StatusOr<PoseGraph> g = PoseGraph::FromDataset(*dataset_);
    ASSERT_TRUE(g.ok()) << g.status();
    graph_ = new PoseGraph(*g);
  }
  static PairOptions Options() {
    PairOptions o;
    o.query_runs = {1, 2, 3, 4, 5, 6};
    o.train_pairs = 150;
    o.test_pairs = 40;
    o.seed = 5;
    return o;
  }
  static std::string* root_;
  static TestDataset* world_;
  static UtiasDataset* dataset_;
  static PoseGraph* graph_;
};
std::string* SamplesTest::root_;
TestDataset* SamplesTest::world_;
UtiasDataset* SamplesTest::dataset_;
PoseGraph* SamplesTest::graph_;

TEST_F(SamplesTest, GraphDistancesAndTransformsMatchTheWorld) {
  EXPECT_EQ(graph_->num_vertices(), 7u * 30u);
  EXPECT_EQ(graph_->num_edges(), 29u + 6u * 30u);
  EXPECT_EQ(*graph_->TopologicalDistance({3, 10}, {0, 13}), 4);
  EXPECT_EQ(*graph_->TopologicalDistance({3, 10}, {5, 11}), 3);
  EXPECT_EQ(graph_->TopologicalDistance({3, 10}, {9, 1}).status().code(), StatusCode::kNotFound);
  for (auto [from, to] : {std::pair<VertexId, VertexId>{{0, 2}, {4, 5}}, {{6, 20}, {1, 17}}}) {
    const SE3 expected =
        world_->T_world_vehicle.at(to).Inverse() * world_->T_world_vehicle.at(from);
    const SE3 T = *graph_->Transform(from, to);
    EXPECT_LT((T.Matrix() - expected.Matrix()).norm(), 1e-12);
  }
  const auto n = graph_->Neighbours({2, 15}, 2);
  // (0,15) at 1; (0,14), (0,16) and the other runs' vertex 15 at 2.
  ASSERT_EQ(n.size(), 1u + 2u + 5u);
  EXPECT_EQ(n[0].first, (VertexId{0, 15}));
  EXPECT_EQ(n[0].second, 1);
}

TEST_F(SamplesTest, CameraLabelMovesPointsFromSourceToTargetCamera) {
  const CameraMounting mounting = *dataset_->calibration.Mounting();
  const VertexId source{0, 8}, target{4, 10};
  const RelativePose T_ts = *CameraFrameLabel(*graph_, mounting, source, target);
  // Independently: source camera -> source vehicle -> world -> target vehicle -> target camera.
  const Eigen::Vector3d p_s(0.3, -0.2, 6.0);
  const Eigen::Vector3d p_world =
      world_->T_world_vehicle.at(source) * (mounting.T_sv().Inverse() * p_s);
  const Eigen::Vector3d p_t =
      mounting.T_sv() * (world_->T_world_vehicle.at(target).Inverse() * p_world);
  EXPECT_LT((T_ts.Apply(p_s) - p_t).norm(), 1e-10);
}

TEST_F(SamplesTest, SameSeedSamePairsCountsAsRequestedSplitsDisjoint) {
  const PairOptions o = Options();
  StatusOr<SampledPairs> a = SamplePairs(*dataset_, *graph_, o);
  ASSERT_TRUE(a.ok()) << a.status();
  StatusOr<SampledPairs> b = SamplePairs(*dataset_, *graph_, o);
  ASSERT_TRUE(b.ok());
  ASSERT_EQ(a->train.size(), 150u);
  ASSERT_EQ(a->test.size(), 40u);
  // Every third query run tests, spread out: of 1..6 that is 2 and 5.
  EXPECT_EQ(a->plan.test_runs, (std::vector<int>{2, 5}));
  EXPECT_EQ(a->plan.train_runs, (std::vector<int>{1, 3, 4, 6}));
  std::set<std::pair<VertexId, VertexId>> train_pairs, test_pairs;
  for (size_t i = 0; i < a->train.size(); ++i) {
    const Sample& s = a->train[i];
    EXPECT_EQ(s.source, b->train[i].source);
    EXPECT_EQ(s.target, b->train[i].target);
    EXPECT_EQ(s.id, static_cast<int64_t>(i));
    EXPECT_EQ(s.source.run, 0);
    EXPECT_TRUE(s.target.run != 2 && s.target.run != 5);
    EXPECT_LE(*graph_->TopologicalDistance(s.source, s.target), 4);
    train_pairs.insert({s.source, s.target});
  }
  for (const Sample& s : a->test) {
    EXPECT_TRUE(s.target.run == 2 || s.target.run == 5);
    EXPECT_GE(s.id, 150);
    test_pairs.insert({s.source, s.target});
  }
  EXPECT_EQ(train_pairs.size(), 150u) << "no pair twice";
  EXPECT_EQ(test_pairs.size(), 40u);
  for (const auto& p : test_pairs) EXPECT_EQ(train_pairs.count(p), 0u);

  PairOptions other = o;
  other.seed = 6;
  StatusOr<SampledPairs> c = SamplePairs(*dataset_, *graph_, other);
  ASSERT_TRUE(c.ok());
  int same = 0;
  for (size_t i = 0; i < c->train.size(); ++i) {
    same += c->train[i].source == a->train[i].source && c->train[i].target == a->train[i].target;
  }
  EXPECT_LT(same, 20) << "another seed draws other pairs";
}

TEST_F(SamplesTest, TooFewCandidatesIsAPreciseError) {
  PairOptions o = Options();
  // 2 test runs x 30 vertices x at most 7 teach vertices within 4 edges.
  const size_t pool = CandidatePairs(*graph_, 0, {2, 5}, 4).size();
  EXPECT_EQ(pool, 2u * (30 * 7 - 2 * (3 + 2 + 1)));
  o.test_pairs = static_cast<int>(pool) + 1;
  StatusOr<SampledPairs> s = SamplePairs(*dataset_, *graph_, o);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), StatusCode::kFailedPrecondition);
  EXPECT_NE(s.status().message().find(fmt::format("offer only {}", pool)), std::string::npos)
      << s.status();
}

TEST_F(SamplesTest, NightRunsComeFromTimestamps) {
  // The test world's run r has its median image at 1468000000 s + r h + 15 s (UTC).
  for (int r = 0; r < 7; ++r) {
    const double expected = std::fmod((1468000000.0 + 15 + 3600.0 * r) / 3600.0 - 4.0, 24.0);
    EXPECT_NEAR(*RunLocalHour(*dataset_->FindRun(r), -4.0), expected, 1e-6);
  }
  // Local hour of run 0 is 13.78: a night window of [16, 18) holds runs 3 and 4.
  PairOptions o;
  o.night_start_hour = 16;
  o.night_end_hour = 18;
  o.train_pairs = 10;
  o.test_pairs = 10;
  StatusOr<SplitPlan> plan = PlanSplits(*dataset_, o);
  ASSERT_TRUE(plan.ok()) << plan.status();
  EXPECT_EQ(plan->train_runs, (std::vector<int>{3}));
  EXPECT_EQ(plan->test_runs, (std::vector<int>{4}));
  o.night_start_hour = 1;
  o.night_end_hour = 2;
  EXPECT_EQ(PlanSplits(*dataset_, o).status().code(), StatusCode::kFailedPrecondition);
}

TEST_F(SamplesTest, ManifestRoundTripsExactlyAndDetectsDamage) {
  const PairOptions o = Options();
  const SampledPairs pairs = *SamplePairs(*dataset_, *graph_, o);
  const Manifest m = MakeManifest(*dataset_, o, pairs);
  const std::string path = MakeTempDir("manifest") + "/split.txt";
  ASSERT_TRUE(WriteManifest(path, m).ok());
  StatusOr<Manifest> back = ReadManifest(path);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->plan.train_runs, m.plan.train_runs);
  EXPECT_EQ(back->plan.test_runs, m.plan.test_runs);
  EXPECT_EQ(back->seed, 5);
  ASSERT_EQ(back->train.size(), m.train.size());
  ASSERT_EQ(back->test.size(), m.test.size());
  for (size_t i = 0; i < m.test.size(); ++i) {
    const auto a = m.test[i].T_ts.se3().RowMajor(), b = back->test[i].T_ts.se3().RowMajor();
    EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(a)), 0);
    EXPECT_EQ(back->test[i].id, m.test[i].id);
    EXPECT_EQ(back->test[i].target, m.test[i].target);
  }
  EXPECT_TRUE(CheckManifestMatches(*back, *dataset_).ok());
  EXPECT_EQ(FormatManifest(*back), FormatManifest(m)) << "a read manifest writes back the same";

  const std::string text = *ReadFileToString(path);
  // An edited digit breaks the checksum.
  std::string edited = text;
  edited[edited.find("train,3,") + 8] ^= 1;
  StatusOr<Manifest> e = ParseManifest(edited, path);
  EXPECT_EQ(e.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(e.status().message().find("checksum mismatch"), std::string::npos) << e.status();
  // Truncation loses the closing line.
  EXPECT_EQ(ParseManifest(text.substr(0, text.size() / 2), path).status().code(),
            StatusCode::kDataLoss);
  // A malformed line with a valid checksum: INVALID_ARGUMENT naming the line.
  std::string body = text.substr(0, text.rfind("sha256 "));
  const size_t line3 = body.find("reference_run");
  body.replace(line3, 15, "reference_run x");
  body.erase(line3 + 15, body.find('\n', line3) - line3 - 15);
  StatusOr<Manifest> bad = ParseManifest(body + "sha256 " + Sha256Hex(body) + "\n", path);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.status().message().rfind(path + ":4: bad value for reference_run", 0), 0u)
      << bad.status();
}

TEST_F(SamplesTest, FingerprintChangesWithTheGraph) {
  UtiasDataset changed = *dataset_;
  changed.runs[1].edges[0].T_row_major[3] += 1e-9;
  EXPECT_NE(DatasetFingerprint(changed), DatasetFingerprint(*dataset_));
  Manifest m;
  m.dataset_sha256 = DatasetFingerprint(*dataset_);
  EXPECT_EQ(CheckManifestMatches(m, changed).code(), StatusCode::kFailedPrecondition);
}

// The paper's scale on an in-memory graph shaped like In-the-Dark (39 runs): 20,000 training
// and 4,000 test pairs from nine night runs split by run.
TEST(ProtocolScaleTest, PaperCountsFromAnInTheDarkSizedGraph) {
  UtiasDataset ds;
  const int runs = 39, frames = 600;
  for (int run = 0; run < runs; ++run) {
    RunData r;
    r.run = run;
    for (int i = 0; i < frames; ++i) {
      r.poses.push_back(i);
      if (run == 0 && i + 1 == frames) continue;
      const SE3 T(RotationFromRollPitchYaw(0, 0, 0.001 * i), Eigen::Vector3d(-0.7, 0.01 * run, 0));
      r.edges.push_back(MakeEdge({run, i}, run == 0 ? VertexId{0, i + 1} : VertexId{0, i}, T));
    }
    ds.runs.push_back(r);
  }
  const PoseGraph graph = *PoseGraph::FromDataset(ds);
  PairOptions o;
  o.query_runs = {21, 22, 23, 24, 25, 26, 27, 28, 29};
  const auto start = std::chrono::steady_clock::now();
  StatusOr<SampledPairs> pairs = SamplePairs(ds, graph, o);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(pairs.ok()) << pairs.status();
  EXPECT_EQ(pairs->train.size(), 20000u);
  EXPECT_EQ(pairs->test.size(), 4000u);
  EXPECT_EQ(pairs->plan.test_runs, (std::vector<int>{22, 25, 28}));
  std::set<int> train_runs;
  for (const Sample& s : pairs->train) train_runs.insert(s.target.run);
  EXPECT_EQ(train_runs, (std::set<int>{21, 23, 24, 26, 27, 29}));
  std::printf("sampled 24,000 pairs from %zu vertices in %.2f s\n", graph.num_vertices(), seconds);
}

}  // namespace
}  // namespace noctua
