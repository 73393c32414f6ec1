// The LocalizePair service in process, on real rendered stereo pairs with known geometry and the
// real classical pipeline (CreateLocalizer("sift")): RPC and local results agree, keyframes are
// cached and shared, bad input is INVALID_ARGUMENT naming the field while the server keeps
// serving, a full queue answers RESOURCE_EXHAUSTED, an expired request is not computed, a hot
// reload neither fails a running request nor accepts a broken checkpoint, the token is enforced.
#include "server/localizer/localization_service.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <sys/stat.h>

#include "client/remote_localizer.h"
#include "core/data/image_codec.h"
#include "proto/convert/geometry_convert.h"
#include "proto/convert/localization_convert.h"
#include "tests/localize_service/service_harness.h"
#include "tests/localize_service/test_pairs.h"

namespace noctua {
namespace {

using testing::MakeTestPair;
using testing::PngRequest;
using testing::ServiceHarness;
using testing::TestConfig;
using testing::TestPair;

constexpr double kPi = 3.14159265358979323846;

std::unique_ptr<Localizer> LocalSift() {
  LocalizerSpec spec;
  spec.method = "sift";
  StatusOr<std::unique_ptr<Localizer>> l = CreateLocalizer(spec, TestConfig());
  EXPECT_TRUE(l.ok()) << l.status();
  return std::move(*l);
}

Eigen::Matrix4d MatrixOf(const v1::LocalizePairResponse& r) {
  Eigen::Matrix4d M;
  for (int i = 0; i < 16; ++i) M(i / 4, i % 4) = r.t_target_source().matrix(i);
  return M;
}

std::string TempFile(const std::string& name, const std::string& content) {
  const std::string path = ::testing::TempDir() + "/noctua_svc_" + name;
  std::ofstream(path, std::ios::binary) << content;
  return path;
}

TEST(LocalizationServiceTest, RpcAndLocalAgreeOnRenderedPairs) {
  ServiceHarness h;
  std::unique_ptr<Localizer> local = LocalSift();
  for (const auto& [forward, right, yaw] : {std::tuple{0.3, 0.1, 3.0}, {0.5, -0.2, -4.0}}) {
    const TestPair pair = MakeTestPair(forward, right, yaw);
    StatusOr<LocalizationResult> expected =
        local->Localize(pair.source, pair.target, TestConfig().ransac);
    ASSERT_TRUE(expected.ok()) << expected.status();
    ASSERT_TRUE(expected->localized());
    // The real pipeline finds the true motion (a check on the test data, not the service).
    EXPECT_LT(SE3::TranslationDistance(expected->T_target_source.se3(), pair.T_target_source),
              0.05);
    EXPECT_LT(SE3::RotationAngle(expected->T_target_source.se3(), pair.T_target_source) * 180 / kPi,
              1.0);

    v1::LocalizePairResponse png;
    grpc::Status s = h.LocalizePair(PngRequest(pair), &png);
    ASSERT_TRUE(s.ok()) << s.error_message();
    EXPECT_EQ(png.outcome(), v1::OUTCOME_LOCALIZED);
    EXPECT_EQ(png.inliers(), expected->inliers);
    EXPECT_EQ(png.candidates(), expected->candidates);
    EXPECT_LT((MatrixOf(png) - expected->T_target_source.se3().Matrix()).cwiseAbs().maxCoeff(),
              1e-9);
    EXPECT_EQ(png.model_version(), "sift@builtin");
    EXPECT_GT(png.timings().disparity_ms(), 0.0);
    EXPECT_GT(png.timings().decode_ms(), 0.0);
    EXPECT_FALSE(png.source_cached());

    // Raw pixels give the same answer as PNG (both lossless).
    v1::LocalizePairRequest raw;
    EncodeStereoPairRaw(pair.source, raw.mutable_source());
    EncodeStereoPairRaw(pair.target, raw.mutable_target());
    v1::LocalizePairResponse raw_response;
    ASSERT_TRUE(h.LocalizePair(raw, &raw_response).ok());
    EXPECT_EQ(MatrixOf(raw_response), MatrixOf(png));
  }
}

TEST(LocalizationServiceTest, RemoteLocalizerIsALocalizerOverTheRpc) {
  ServiceHarness h;
  RemoteLocalizerOptions options;
  options.rpc.server = h.address();
  options.include_matches = true;
  StatusOr<std::unique_ptr<RemoteLocalizer>> remote = RemoteLocalizer::Connect(options);
  ASSERT_TRUE(remote.ok()) << remote.status();
  EXPECT_EQ((*remote)->method(), "sift");
  EXPECT_EQ((*remote)->model_version(), "sift@builtin");
  EXPECT_EQ((*remote)->size_multiple(), 1);

  const TestPair pair = MakeTestPair();
  RansacOptions ransac = TestConfig().ransac;
  ransac.seed = 5;  // sent as is: the server must use exactly these options
  StatusOr<LocalizationResult> expected = LocalSift()->Localize(pair.source, pair.target, ransac);
  ASSERT_TRUE(expected.ok());
  StatusOr<LocalizationResult> got = (*remote)->Localize(pair.source, pair.target, ransac);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->outcome, expected->outcome);
  EXPECT_EQ(got->inliers, expected->inliers);
  EXPECT_LT((got->T_target_source.se3().Matrix() - expected->T_target_source.se3().Matrix())
                .cwiseAbs()
                .maxCoeff(),
            1e-9);
  EXPECT_EQ(got->source_points.size(), expected->source_points.size());
  EXPECT_EQ(got->inlier_mask, expected->inlier_mask);
  // Prepare(kSource) registered a keyframe on the server.
  EXPECT_EQ(h.service().keyframes().size(), 1);

  // A keyframe evicted behind the client's back is registered again transparently.
  StatusOr<std::shared_ptr<const PreparedFrame>> source =
      (*remote)->Prepare(pair.source, FrameRole::kSource);
  StatusOr<std::shared_ptr<const PreparedFrame>> target =
      (*remote)->Prepare(pair.target, FrameRole::kTarget);
  ASSERT_TRUE(source.ok() && target.ok());
  ASSERT_TRUE(h.service().keyframes().Erase(KeyframeCache::IdOf(pair.source)));
  StatusOr<LocalizationResult> again = (*remote)->Match(**source, **target, ransac);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->inliers, expected->inliers);
  // Frames of another localizer are refused.
  std::shared_ptr<const PreparedFrame> foreign = *LocalSift()->Prepare(pair.target, FrameRole::kTarget);
  EXPECT_EQ((*remote)->Match(**source, *foreign, ransac).status().code(),
            StatusCode::kInvalidArgument);
}

// The pretrained XFeat row served as any other method: the RPC answers what the local
// localizer answers, names the weights it used, and a registered keyframe's features are
// reused.
TEST(LocalizationServiceTest, ServesThePretrainedXFeatRowLikeTheLocalPipeline) {
  ServiceHarness h(ServiceHarness::DefaultOptions(), "", "xfeat");
  LocalizerSpec spec;
  spec.method = "xfeat";
  StatusOr<std::unique_ptr<Localizer>> local = CreateLocalizer(spec, TestConfig());
  ASSERT_TRUE(local.ok()) << local.status();
  const TestPair pair = MakeTestPair(0.3, 0.1, 3.0);
  StatusOr<LocalizationResult> expected =
      (*local)->Localize(pair.source, pair.target, TestConfig().ransac);
  ASSERT_TRUE(expected.ok()) << expected.status();
  ASSERT_TRUE(expected->localized()) << RansacOutcomeName(expected->outcome);
  EXPECT_LT(SE3::TranslationDistance(expected->T_target_source.se3(), pair.T_target_source),
            0.1);

  v1::LocalizePairRequest request = PngRequest(pair);
  v1::LocalizePairResponse response;
  grpc::Status s = h.LocalizePair(request, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(response.outcome(), v1::OUTCOME_LOCALIZED);
  EXPECT_EQ(response.inliers(), expected->inliers);
  EXPECT_LT((MatrixOf(response) - expected->T_target_source.se3().Matrix()).cwiseAbs().maxCoeff(),
            1e-9);
  EXPECT_EQ(response.model_version(), (*local)->model_version());
  EXPECT_EQ(response.model_version().rfind("xfeat@", 0), 0u);

  v1::RegisterKeyframeResponse reg;
  ASSERT_TRUE(h.RegisterKeyframe(request.source(), &reg).ok());
  v1::LocalizePairRequest by_id = request;
  by_id.set_source_keyframe_id(reg.keyframe_id());
  v1::LocalizePairResponse cached;
  ASSERT_TRUE(h.LocalizePair(by_id, &cached).ok());
  EXPECT_TRUE(cached.source_cached());
  EXPECT_EQ(MatrixOf(cached), MatrixOf(response));
}

TEST(LocalizationServiceTest, KeyframesAreCachedSharedAndEvictedLeastRecentlyUsedFirst) {
  LocalizationServiceOptions options = ServiceHarness::DefaultOptions();
  options.max_keyframes = 2;
  options.workers = 4;
  ServiceHarness h(options);
  const TestPair pair = MakeTestPair();
  v1::LocalizePairRequest inline_request = PngRequest(pair);
  v1::RegisterKeyframeResponse reg;
  ASSERT_TRUE(h.RegisterKeyframe(inline_request.source(), &reg).ok());
  EXPECT_EQ(reg.keyframe_id(), KeyframeCache::IdOf(pair.source));
  EXPECT_FALSE(reg.already_registered());
  EXPECT_GT(reg.memory_bytes(), 2 * 128 * 96);
  v1::RegisterKeyframeResponse again;
  ASSERT_TRUE(h.RegisterKeyframe(inline_request.source(), &again).ok());
  EXPECT_EQ(again.keyframe_id(), reg.keyframe_id());
  EXPECT_TRUE(again.already_registered());

  v1::LocalizePairResponse inline_response, keyframe_response;
  ASSERT_TRUE(h.LocalizePair(inline_request, &inline_response).ok());
  v1::LocalizePairRequest by_id = inline_request;
  by_id.set_source_keyframe_id(reg.keyframe_id());
  ASSERT_TRUE(h.LocalizePair(by_id, &keyframe_response).ok());
  EXPECT_EQ(MatrixOf(keyframe_response), MatrixOf(inline_response));
  EXPECT_EQ(keyframe_response.inliers(), inline_response.inliers());
  EXPECT_TRUE(keyframe_response.source_cached());
  EXPECT_FALSE(inline_response.source_cached());

  // After a model swap, concurrent requests against the keyframe prepare it once and share it.
  LocalizerSpec sift;
  sift.method = "sift";
  ASSERT_TRUE(h.service().Reload(sift).ok());
  const uint64_t misses = h.service().keyframes().misses();
  const uint64_t hits = h.service().keyframes().hits();
  std::vector<std::thread> threads;
  std::vector<v1::LocalizePairResponse> responses(4);
  std::vector<grpc::Status> statuses(4);
  for (int i = 0; i < 4; ++i) {
    threads.emplace_back([&, i] { statuses[i] = h.LocalizePair(by_id, &responses[i]); });
  }
  for (std::thread& t : threads) t.join();
  int cached = 0;
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(statuses[i].ok()) << statuses[i].error_message();
    EXPECT_EQ(MatrixOf(responses[i]), MatrixOf(inline_response));
    cached += responses[i].source_cached() ? 1 : 0;
  }
  EXPECT_EQ(h.service().keyframes().misses(), misses + 1);
  EXPECT_EQ(h.service().keyframes().hits(), hits + 3);
  EXPECT_EQ(cached, 3);

  // Least recently used first: register two more; the first (used least recently) goes.
  const TestPair p2 = MakeTestPair(0.5, -0.2, -4.0);
  v1::RegisterKeyframeResponse r2, r3;
  ASSERT_TRUE(h.RegisterKeyframe(PngRequest(p2).target(), &r2).ok());
  EXPECT_EQ(r2.evicted_ids_size(), 0);
  ASSERT_TRUE(h.RegisterKeyframe(PngRequest(p2).source(), &r3).ok());  // == pair.source
  EXPECT_TRUE(r3.already_registered());
  ASSERT_TRUE(h.RegisterKeyframe(inline_request.target(), &r3).ok());
  ASSERT_EQ(r3.evicted_ids_size(), 1);
  EXPECT_EQ(r3.evicted_ids(0), r2.keyframe_id());  // reg was refreshed more recently
  EXPECT_EQ(h.service().keyframes().size(), 2);

  // Unknown and unregistered ids are INVALID_ARGUMENT naming the field.
  v1::LocalizePairRequest unknown = by_id;
  unknown.set_source_keyframe_id(r2.keyframe_id());
  v1::LocalizePairResponse r;
  grpc::Status s = h.LocalizePair(unknown, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message().rfind("source_keyframe_id: unknown keyframe", 0), 0u)
      << s.error_message();
  grpc::ClientContext ctx;
  v1::UnregisterKeyframeRequest unreg;
  unreg.set_keyframe_id(reg.keyframe_id());
  v1::UnregisterKeyframeResponse unreg_response;
  ASSERT_TRUE(h.stub().UnregisterKeyframe(&ctx, unreg, &unreg_response).ok());
  EXPECT_TRUE(unreg_response.removed());
  EXPECT_EQ(h.LocalizePair(by_id, &r).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  // A keyframe of another size than the target.
  v1::StereoPair small;
  Image half(64, 48, 1);
  for (int y = 0; y < 48; ++y) {
    for (int x = 0; x < 64; ++x) half.at(x, y) = pair.source.left.at(2 * x, 2 * y);
  }
  small.mutable_left()->set_encoded(*EncodePng(half));
  small.mutable_right()->set_encoded(*EncodePng(half));
  ToProto(pair.source.calibration.Scaled(0.5, 0.5), small.mutable_calibration());
  v1::RegisterKeyframeResponse small_reg;
  ASSERT_TRUE(h.RegisterKeyframe(small, &small_reg).ok());
  v1::LocalizePairRequest mismatch = by_id;
  mismatch.set_source_keyframe_id(small_reg.keyframe_id());
  s = h.LocalizePair(mismatch, &r);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(s.error_message(), "target: 128 x 96 differs from source_keyframe_id's 64 x 48");
}

TEST(LocalizationServiceTest, KeyframeCacheSharesOnePrepareAcrossThreads) {
  std::unique_ptr<Localizer> sift = LocalSift();
  auto model = std::make_shared<LoadedModel>();
  model->localizer = std::shared_ptr<const Localizer>(std::move(sift));
  model->generation = 1;
  KeyframeCache cache(4, int64_t{64} << 20);
  StatusOr<KeyframeCache::Registration> reg = cache.Register(MakeTestPair().source, *model);
  ASSERT_TRUE(reg.ok()) << reg.status();
  auto next = std::make_shared<LoadedModel>(*model);
  next->generation = 2;
  std::vector<std::thread> threads;
  std::vector<KeyframeCache::Lease> leases(8);
  for (int i = 0; i < 8; ++i) {
    threads.emplace_back([&, i] { leases[i] = *cache.Acquire(reg->id, *next); });
  }
  for (std::thread& t : threads) t.join();
  int computed = 0;
  for (const KeyframeCache::Lease& l : leases) {
    computed += l.computed ? 1 : 0;
    EXPECT_EQ(l.prepared.get(), leases[0].prepared.get());
    EXPECT_EQ(l.width, 128);
  }
  EXPECT_EQ(computed, 1);
  // An older model than the cached state prepares privately and leaves the cache alone.
  KeyframeCache::Lease old = *cache.Acquire(reg->id, *model);
  EXPECT_TRUE(old.computed);
  EXPECT_NE(old.prepared.get(), leases[0].prepared.get());
  EXPECT_FALSE(cache.Acquire(reg->id, *next)->computed);
  EXPECT_EQ(cache.Acquire("kf-00000000000000000000000000000000", *next).status().code(),
            StatusCode::kNotFound);
  // A byte budget smaller than one keyframe refuses it.
  KeyframeCache tiny(4, 1000);
  EXPECT_EQ(tiny.Register(MakeTestPair().source, *model).status().code(),
            StatusCode::kResourceExhausted);
  EXPECT_EQ(tiny.size(), 0);
}

TEST(LocalizationServiceTest, EveryBadInputIsInvalidArgumentAndTheNextGoodRequestSucceeds) {
  LocalizationServiceOptions options = ServiceHarness::DefaultOptions();
  options.limits.max_image_bytes = 64 * 1024;  // the gRPC limit: 4 x 64 KiB + 1 MiB
  ServiceHarness h(options);
  const TestPair pair = MakeTestPair();
  const v1::LocalizePairRequest good = PngRequest(pair);
  const std::string png = good.target().left().encoded();

  std::vector<std::pair<std::string, v1::LocalizePairRequest>> cases;
  auto add = [&](const std::string& prefix, const std::function<void(v1::LocalizePairRequest*)>& f) {
    v1::LocalizePairRequest r = good;
    f(&r);
    cases.emplace_back(prefix, r);
  };
  add("target.left: image is empty", [](auto* r) { r->mutable_target()->mutable_left()->set_encoded(""); });
  add("source.right: not a PNG or JPEG image",
      [](auto* r) { r->mutable_source()->mutable_right()->set_encoded(std::string(500, 'x')); });
  add("target.right: corrupt PNG", [&](auto* r) {
    r->mutable_target()->mutable_right()->set_encoded(png.substr(0, png.size() - 100));
  });
  add("target.right: 64 x 48 differs from target.left's 128 x 96", [&](auto* r) {
    r->mutable_target()->mutable_right()->set_encoded(*EncodePng(Image(64, 48, 1)));
  });
  add("target: 64 x 48 differs from source's 128 x 96", [&](auto* r) {
    r->mutable_target()->mutable_left()->set_encoded(*EncodePng(Image(64, 48, 1)));
    r->mutable_target()->mutable_right()->set_encoded(*EncodePng(Image(64, 48, 1)));
  });
  add("target.left: 1000 x 1100 exceeds the size limit of 1024 x 1024", [&](auto* r) {
    std::string big = *EncodePng(Image(16, 16, 1));  // a header claiming 1000 x 1100
    const unsigned char size[8] = {0, 0, 0x03, 0xE8, 0, 0, 0x04, 0x4C};
    std::memcpy(&big[16], size, 8);
    r->mutable_target()->mutable_left()->set_encoded(big);
  });
  add("source.left:", [&](auto* r) {  // 100 KB of bytes: over the per-image limit
    Image noise(300, 300, 1);
    for (size_t i = 0; i < noise.size_bytes(); ++i) noise.data()[i] = static_cast<uint8_t>(i * 7919 % 251);
    r->mutable_source()->mutable_left()->set_encoded(*EncodePng(noise, 0));
  });
  add("target.calibration.fu: must be finite and > 0",
      [](auto* r) { r->mutable_target()->mutable_calibration()->set_fu(std::nan("")); });
  add("source.calibration.baseline: must be finite and > 0",
      [](auto* r) { r->mutable_source()->mutable_calibration()->set_baseline(0); });
  add("source.calibration: required", [](auto* r) { r->mutable_source()->clear_calibration(); });
  add("ransac.sample_size: must be >= 3",
      [](auto* r) { r->mutable_ransac()->mutable_sample_size()->set_value(1); });
  add("source_keyframe_id: unknown keyframe",
      [](auto* r) { r->set_source_keyframe_id("kf-0123456789abcdef0123456789abcdef"); });
  add("source_keyframe_id: 'nope' is not a keyframe id",
      [](auto* r) { r->set_source_keyframe_id("nope"); });
  add("source: required", [](auto* r) { r->clear_source(); });

  for (const auto& [prefix, request] : cases) {
    v1::LocalizePairResponse response;
    grpc::Status s = h.LocalizePair(request, &response);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << prefix << ": " << s.error_message();
    EXPECT_EQ(s.error_message().rfind(prefix, 0), 0u) << s.error_message();
    v1::LocalizePairResponse ok;
    grpc::Status next = h.LocalizePair(good, &ok);
    ASSERT_TRUE(next.ok()) << "after " << prefix << ": " << next.error_message();
    EXPECT_EQ(ok.outcome(), v1::OUTCOME_LOCALIZED);
  }

  // Asking for another method or model version is refused, not silently answered.
  v1::LocalizePairRequest other = good;
  other.set_method("orb");
  v1::LocalizePairResponse response;
  grpc::Status s = h.LocalizePair(other, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(s.error_message(), "method: this server serves 'sift', not 'orb'");
  other.set_method("sift");
  other.set_model_version("sift@other");
  EXPECT_EQ(h.LocalizePair(other, &response).error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  other.set_model_version("sift@builtin");
  EXPECT_TRUE(h.LocalizePair(other, &response).ok());

  // The gRPC receive limit matches the image limit: 4 x 64 KiB + 1 MiB passes the transport
  // (and is refused by validation, naming the field), more is refused by gRPC itself.
  v1::LocalizePairRequest fits = good;
  fits.mutable_source()->mutable_left()->set_encoded(std::string(1200 * 1024, 'x'));
  s = h.LocalizePair(fits, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  EXPECT_EQ(s.error_message().rfind("source.left: ", 0), 0u) << s.error_message();
  v1::LocalizePairRequest too_big = good;
  too_big.mutable_source()->mutable_left()->set_encoded(std::string(1400 * 1024, 'x'));
  EXPECT_EQ(h.LocalizePair(too_big, &response).error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_TRUE(h.LocalizePair(good, &response).ok());
}

// inference.batch_max: requests held at the gate and let go together reach the MatchBatcher
// together; each gets the answer it gets alone.
TEST(LocalizationServiceTest, ConcurrentRequestsShareMatchBatchesAndGetTheirOwnAnswers) {
  LocalizationServiceOptions options = ServiceHarness::DefaultOptions();
  options.workers = 4;
  ServiceHarness h(options, "", "sift", MatchBatcherOptions{4, 300000});
  std::unique_ptr<Localizer> local = LocalSift();
  const std::vector<TestPair> pairs = {MakeTestPair(), MakeTestPair(0.5, -0.2, -4.0),
                                       MakeTestPair(0.2, 0.3, 2.0), MakeTestPair(0.6, 0.0, -1.0)};
  std::vector<LocalizationResult> expected;
  for (const TestPair& p : pairs) {
    StatusOr<LocalizationResult> r = local->Localize(p.source, p.target, TestConfig().ransac);
    ASSERT_TRUE(r.ok()) << r.status();
    expected.push_back(*r);
  }
  h.gate().Close();
  std::vector<grpc::Status> statuses(pairs.size());
  std::vector<v1::LocalizePairResponse> responses(pairs.size());
  std::vector<std::thread> threads;
  for (size_t i = 0; i < pairs.size(); ++i) {
    threads.emplace_back(
        [&, i] { statuses[i] = h.LocalizePair(PngRequest(pairs[i]), &responses[i]); });
  }
  ASSERT_TRUE(h.gate().WaitForArrivals(static_cast<int>(pairs.size()), 30));
  h.gate().Open();
  for (std::thread& t : threads) t.join();
  for (size_t i = 0; i < pairs.size(); ++i) {
    ASSERT_TRUE(statuses[i].ok()) << statuses[i].error_message();
    EXPECT_EQ(responses[i].inliers(), expected[i].inliers) << i;
    EXPECT_EQ(responses[i].candidates(), expected[i].candidates) << i;
    EXPECT_LT(
        (MatrixOf(responses[i]) - expected[i].T_target_source.se3().Matrix()).cwiseAbs().maxCoeff(),
        1e-9)
        << i;
  }
  std::shared_ptr<const LoadedModel> model = h.models().Current();
  ASSERT_TRUE(model && model->batcher);
  const MatchBatcher::Stats stats = model->batcher->stats();
  EXPECT_EQ(stats.pairs, 4);
  EXPECT_GE(stats.largest, 2);  // a 300 ms window: the four released together share batches
  EXPECT_LT(stats.batches, 4);
}

TEST(LocalizationServiceTest, AFullQueueAnswersResourceExhausted) {
  LocalizationServiceOptions options = ServiceHarness::DefaultOptions();
  options.workers = 1;
  options.queue_capacity = 2;
  ServiceHarness h(options);
  const v1::LocalizePairRequest good = PngRequest(MakeTestPair());
  h.gate().Close();
  std::vector<std::thread> threads;
  std::vector<grpc::Status> statuses(3);
  std::vector<v1::LocalizePairResponse> responses(3);
  threads.emplace_back([&] { statuses[0] = h.LocalizePair(good, &responses[0]); });
  ASSERT_TRUE(h.gate().WaitForArrivals(1, 30));  // the only worker is held inside Prepare
  for (int i = 1; i < 3; ++i) {
    threads.emplace_back([&, i] { statuses[i] = h.LocalizePair(good, &responses[i]); });
  }
  // Both wait in the queue; the next one does not fit.
  for (int i = 0; i < 500 && h.metrics().Value("noctua_localizer_queue_depth") < 2; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(h.metrics().Value("noctua_localizer_queue_depth"), 2);
  v1::LocalizePairResponse rejected;
  grpc::Status s = h.LocalizePair(good, &rejected);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(s.error_message().find("queue is full"), std::string::npos) << s.error_message();
  // A batch that does not fit is refused whole.
  v1::LocalizeBatchRequest batch;
  *batch.add_requests() = good;
  grpc::ClientContext ctx;
  v1::LocalizeBatchResponse batch_response;
  EXPECT_EQ(h.stub().LocalizeBatch(&ctx, batch, &batch_response).error_code(),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
  h.gate().Open();
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(statuses[i].ok()) << statuses[i].error_message();
    EXPECT_EQ(responses[i].outcome(), v1::OUTCOME_LOCALIZED);
  }
  EXPECT_EQ(h.metrics().Value("noctua_localizer_rejected_total", {{"reason", "queue_full"}}), 2);
  EXPECT_EQ(h.metrics().Value("noctua_localizer_requests_total",
                              {{"method", "LocalizePair"}, {"code", "RESOURCE_EXHAUSTED"}}),
            1);
}

TEST(LocalizationServiceTest, ARequestWhoseDeadlinePassedInTheQueueIsNotComputed) {
  LocalizationServiceOptions options = ServiceHarness::DefaultOptions();
  options.workers = 1;
  ServiceHarness h(options);
  const v1::LocalizePairRequest good = PngRequest(MakeTestPair());
  h.gate().Close();
  grpc::Status first;
  v1::LocalizePairResponse first_response;
  std::thread holder([&] { first = h.LocalizePair(good, &first_response); });
  ASSERT_TRUE(h.gate().WaitForArrivals(1, 30));
  v1::LocalizePairResponse late;
  const grpc::Status s = h.LocalizePair(good, &late, /*timeout_s=*/0.3);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  h.gate().Open();
  holder.join();
  ASSERT_TRUE(first.ok()) << first.error_message();
  // The worker reached the late request only after its deadline: answered, not computed.
  for (int i = 0; i < 500 && h.metrics().Value("noctua_localizer_rejected_total",
                                               {{"reason", "expired"}}) < 1;
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(h.metrics().Value("noctua_localizer_rejected_total", {{"reason", "expired"}}), 1);
  EXPECT_EQ(h.metrics().Value("noctua_localizer_computed_total"), 1);
  EXPECT_EQ(h.gate().arrivals(), 1);  // its target was never prepared
  v1::LocalizePairResponse after;
  EXPECT_TRUE(h.LocalizePair(good, &after).ok());
  EXPECT_EQ(h.gate().arrivals(), 2);
}

// A request that would compute for minutes (ten million RANSAC hypotheses on a real pair)
// stops at the pipeline's next check once its time is up, and its worker serves the next
// request: past --max-request-seconds (the server's own DEADLINE_EXCEEDED names the stage),
// past the client's deadline, and when the client cancels.
TEST(LocalizationServiceTest, ARequestPastItsTimeStopsMidwayAndFreesItsWorker) {
  LocalizationServiceOptions options = ServiceHarness::DefaultOptions();
  options.workers = 1;
  options.max_request_seconds = 1.0;
  options.limits.max_ransac_iterations = 10000000;
  ServiceHarness h(options);
  const v1::LocalizePairRequest good = PngRequest(MakeTestPair());
  v1::LocalizePairRequest endless = good;
  endless.mutable_ransac()->mutable_iterations()->set_value(10000000);
  endless.mutable_ransac()->mutable_adaptive()->set_value(false);
  endless.mutable_ransac()->mutable_early_exit_ratio()->set_value(1.0);
  auto abandoned = [&h](const char* reason) {
    return h.metrics().Value("noctua_localizer_abandoned_total", {{"reason", reason}});
  };
  auto wait_for = [](const std::function<bool()>& done) {
    for (int i = 0; i < 3000 && !done(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return done();
  };

  v1::LocalizePairResponse response;
  grpc::Status s = h.LocalizePair(endless, &response, /*timeout_s=*/600);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_EQ(s.error_message(), "ransac: abandoned, the deadline passed") << s.error_message();
  EXPECT_EQ(abandoned("deadline"), 1);
  v1::LocalizePairResponse next;
  s = h.LocalizePair(good, &next);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(next.outcome(), v1::OUTCOME_LOCALIZED);

  // The client's deadline, shorter than the server's bound: gRPC answers the client; the
  // worker notices at its next check.
  s = h.LocalizePair(endless, &response, /*timeout_s=*/0.4);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  EXPECT_TRUE(wait_for([&] { return abandoned("deadline") + abandoned("cancelled") >= 2; }));

  // The client cancels.
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(600));
  std::thread canceller([&ctx] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    ctx.TryCancel();
  });
  s = h.stub().LocalizePair(&ctx, endless, &response);
  canceller.join();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::CANCELLED);
  EXPECT_TRUE(wait_for([&] { return abandoned("deadline") + abandoned("cancelled") >= 3; }));
  s = h.LocalizePair(good, &next);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(next.outcome(), v1::OUTCOME_LOCALIZED);
  EXPECT_EQ(h.metrics().Value("noctua_localizer_computed_total"), 5);
}

TEST(LocalizationServiceTest, HotReloadKeepsRunningRequestsAndRefusesBrokenCheckpoints) {
  const std::string token = "reload-token-123", admin = "admin-token-123";
  LocalizationServiceOptions options = ServiceHarness::DefaultOptions();
  options.model_dir = ::testing::TempDir();
  ServiceHarness h(options, token, "sift", {1, 0}, admin);
  const v1::LocalizePairRequest good = PngRequest(MakeTestPair());
  auto reload = [&](const std::string& method, const std::string& checkpoint,
                    v1::ReloadModelResponse* response) {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer " + admin);
    v1::ReloadModelRequest request;
    request.set_method(method);
    request.set_checkpoint(checkpoint);
    return h.stub().ReloadModel(&ctx, request, response);
  };

  // A request is inside Prepare on the sift model while the server swaps to orb.
  h.gate().Close();
  grpc::Status in_flight;
  v1::LocalizePairResponse in_flight_response;
  std::thread t([&] { in_flight = h.LocalizePair(good, &in_flight_response, 60, token); });
  ASSERT_TRUE(h.gate().WaitForArrivals(1, 30));
  v1::ReloadModelResponse reloaded;
  grpc::Status s = reload("orb", "", &reloaded);
  ASSERT_TRUE(s.ok()) << s.error_message();
  EXPECT_EQ(reloaded.model_version(), "orb@builtin");
  EXPECT_EQ(reloaded.previous_model_version(), "sift@builtin");
  h.gate().Open();
  t.join();
  ASSERT_TRUE(in_flight.ok()) << in_flight.error_message();
  EXPECT_EQ(in_flight_response.model_version(), "sift@builtin");  // finished on its model
  EXPECT_EQ(in_flight_response.outcome(), v1::OUTCOME_LOCALIZED);
  v1::LocalizePairResponse after;
  ASSERT_TRUE(h.LocalizePair(good, &after, 60, token).ok());
  EXPECT_EQ(after.model_version(), "orb@builtin");

  // Broken checkpoints are refused with their error; orb keeps serving.
  const std::string garbage = TempFile("garbage.ckpt", "this is not a checkpoint at all");
  s = reload("featnet", garbage, &reloaded);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.error_message().find(garbage), std::string::npos) << s.error_message();
  s = reload("featnet", ::testing::TempDir() + "/no_such_checkpoint.ckpt", &reloaded);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::NOT_FOUND) << s.error_message();
  s = reload("no-such-method", "", &reloaded);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << s.error_message();
  ASSERT_TRUE(h.LocalizePair(good, &after, 60, token).ok());
  EXPECT_EQ(after.model_version(), "orb@builtin");
  EXPECT_EQ(after.outcome(), v1::OUTCOME_LOCALIZED);
  EXPECT_EQ(h.metrics().Value("noctua_localizer_model_loads_total", {{"result", "refused"}}), 3);
  EXPECT_EQ(h.metrics().Value("noctua_localizer_model_loads_total", {{"result", "ok"}}), 2);
}

// ReloadModel reads only regular files of bounded size inside --model-dir: a path elsewhere
// (also through "..", a symbolic link or a sibling directory with the same prefix) is
// PERMISSION_DENIED without revealing whether it exists; a FIFO and an oversized file are
// FAILED_PRECONDITION without being opened. The served model stays.
TEST(LocalizationServiceTest, ReloadModelReadsOnlyRegularFilesInsideTheModelDirectory) {
  namespace fs = std::filesystem;
  const std::string token = "reload-token-456", admin = "admin-token-456";
  const std::string dir = ::testing::TempDir() + "/noctua_models";
  fs::remove_all(dir);
  fs::remove_all(dir + "-sibling");
  fs::create_directories(dir);
  fs::create_directories(dir + "-sibling");
  std::ofstream(dir + "/big.ckpt", std::ios::binary) << std::string(4096, 'x');
  std::ofstream(dir + "-sibling/other.ckpt", std::ios::binary) << "x";
  fs::create_symlink("/etc/passwd", dir + "/link.ckpt");
  ASSERT_EQ(mkfifo((dir + "/fifo.ckpt").c_str(), 0600), 0);
  LocalizationServiceOptions options = ServiceHarness::DefaultOptions();
  options.model_dir = dir;
  options.max_checkpoint_bytes = 1024;
  ServiceHarness h(options, token, "sift", {1, 0}, admin);
  const auto reload = [&](const std::string& checkpoint) {
    grpc::ClientContext ctx;
    ctx.AddMetadata("authorization", "Bearer " + admin);
    v1::ReloadModelRequest request;
    request.set_method("featnet");
    request.set_checkpoint(checkpoint);
    v1::ReloadModelResponse response;
    return h.stub().ReloadModel(&ctx, request, &response);
  };
  for (const std::string& path :
       {std::string("/etc/shadow"), std::string("/proc/self/environ"),
        std::string("/no/such/file"), dir + "/../noctua_models-sibling/other.ckpt",
        dir + "-sibling/other.ckpt", std::string("relative.ckpt"), dir + "/link.ckpt"}) {
    const grpc::Status s = reload(path);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::PERMISSION_DENIED) << path << ": "
                                                                   << s.error_message();
  }
  for (const std::string& path : {dir + "/fifo.ckpt", dir + "/big.ckpt", dir}) {
    const grpc::Status s = reload(path);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::FAILED_PRECONDITION) << path << ": "
                                                                     << s.error_message();
  }
  EXPECT_EQ(reload(dir + "/missing.ckpt").error_code(), grpc::StatusCode::NOT_FOUND);

  // Without --model-dir no named file is read at all; switching methods still works.
  ServiceHarness closed(ServiceHarness::DefaultOptions(), token, "sift", {1, 0}, admin);
  grpc::ClientContext ctx;
  ctx.AddMetadata("authorization", "Bearer " + admin);
  v1::ReloadModelRequest request;
  request.set_method("featnet");
  request.set_checkpoint(dir + "/big.ckpt");
  v1::ReloadModelResponse response;
  EXPECT_EQ(closed.stub().ReloadModel(&ctx, request, &response).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  grpc::ClientContext ctx2;
  ctx2.AddMetadata("authorization", "Bearer " + admin);
  request.set_method("orb");
  request.clear_checkpoint();
  ASSERT_TRUE(closed.stub().ReloadModel(&ctx2, request, &response).ok());
  EXPECT_EQ(response.model_version(), "orb@builtin");

  v1::LocalizePairResponse after;
  ASSERT_TRUE(h.LocalizePair(PngRequest(MakeTestPair()), &after, 60, token).ok());
  EXPECT_EQ(after.model_version(), "sift@builtin");
}

TEST(LocalizationServiceTest, TheTokenIsEnforcedAndNeverEchoed) {
  const std::string token = "s3cret-token-value";
  ServiceHarness h(ServiceHarness::DefaultOptions(), token);
  const v1::LocalizePairRequest good = PngRequest(MakeTestPair());
  v1::LocalizePairResponse response;
  grpc::Status s = h.LocalizePair(good, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  s = h.LocalizePair(good, &response, 60, "s3cret-token-valuf");
  EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(s.error_message().find("s3cret"), std::string::npos);
  s = h.LocalizePair(good, &response, 60, token);
  EXPECT_TRUE(s.ok()) << s.error_message();
  grpc::ClientContext ctx;
  v1::ModelInfo info;
  EXPECT_EQ(h.stub().GetModelInfo(&ctx, {}, &info).error_code(), grpc::StatusCode::UNAUTHENTICATED);
  v1::RegisterKeyframeResponse reg;
  EXPECT_EQ(h.RegisterKeyframe(good.source(), &reg).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);

  // Without an admin token the server refuses ReloadModel altogether.
  ServiceHarness open_server;
  grpc::ClientContext reload_ctx;
  v1::ReloadModelRequest request;
  request.set_method("orb");
  v1::ReloadModelResponse reloaded;
  EXPECT_EQ(open_server.stub().ReloadModel(&reload_ctx, request, &reloaded).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_TRUE(ConstantTimeEquals("abc", "abc"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abd"));
  EXPECT_FALSE(ConstantTimeEquals("abc", "abcd"));
}

// Every RPC of the service against every credential: none, a wrong one, the robots' and the
// admin's. A robot's token opens the five localization RPCs and not ReloadModel; the admin
// token opens ReloadModel alone; both are told apart from a stranger's (PERMISSION_DENIED
// against UNAUTHENTICATED).
TEST(LocalizationServiceTest, EachRpcTakesOnlyItsRolesToken) {
  const std::string robot = "robot-token-5c1e", admin = "admin-token-77a0";
  ServiceHarness h(ServiceHarness::DefaultOptions(), robot, "sift", {1, 0}, admin);
  const v1::LocalizePairRequest good = PngRequest(MakeTestPair());
  using Code = grpc::StatusCode;
  using Rpc = std::function<grpc::Status(grpc::ClientContext*)>;
  const std::vector<std::pair<std::string, Rpc>> rpcs = {
      {"LocalizePair", [&](grpc::ClientContext* c) {
         v1::LocalizePairResponse r;
         return h.stub().LocalizePair(c, good, &r);
       }},
      {"LocalizeBatch", [&](grpc::ClientContext* c) {
         v1::LocalizeBatchRequest req;
         *req.add_requests() = good;
         v1::LocalizeBatchResponse r;
         return h.stub().LocalizeBatch(c, req, &r);
       }},
      {"RegisterKeyframe", [&](grpc::ClientContext* c) {
         v1::RegisterKeyframeRequest req;
         *req.mutable_keyframe() = good.source();
         v1::RegisterKeyframeResponse r;
         return h.stub().RegisterKeyframe(c, req, &r);
       }},
      {"UnregisterKeyframe", [&](grpc::ClientContext* c) {
         v1::UnregisterKeyframeRequest req;
         req.set_keyframe_id("kf-" + std::string(32, '0'));  // well formed, not registered
         v1::UnregisterKeyframeResponse r;
         return h.stub().UnregisterKeyframe(c, req, &r);
       }},
      {"GetModelInfo", [&](grpc::ClientContext* c) {
         v1::ModelInfo r;
         return h.stub().GetModelInfo(c, {}, &r);
       }},
      {"ReloadModel", [&](grpc::ClientContext* c) {
         v1::ReloadModelRequest req;
         req.set_method("sift");
         v1::ReloadModelResponse r;
         return h.stub().ReloadModel(c, req, &r);
       }},
  };
  const auto call = [](const Rpc& rpc, const std::string& token) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    if (!token.empty()) ctx.AddMetadata("authorization", "Bearer " + token);
    return rpc(&ctx);
  };
  for (const auto& [name, rpc] : rpcs) {
    const bool admin_rpc = name == "ReloadModel";
    EXPECT_EQ(call(rpc, "").error_code(), Code::UNAUTHENTICATED) << name;
    EXPECT_EQ(call(rpc, "robot-token-5c1f").error_code(), Code::UNAUTHENTICATED) << name;
    const grpc::Status as_robot = call(rpc, robot);
    const grpc::Status as_admin = call(rpc, admin);
    if (admin_rpc) {
      EXPECT_EQ(as_robot.error_code(), Code::PERMISSION_DENIED) << as_robot.error_message();
      EXPECT_NE(as_robot.error_message().find("localize"), std::string::npos)
          << as_robot.error_message();
      EXPECT_TRUE(as_admin.ok()) << as_admin.error_message();
    } else {
      EXPECT_TRUE(as_robot.ok()) << name << ": " << as_robot.error_message();
      EXPECT_EQ(as_admin.error_code(), Code::PERMISSION_DENIED) << name;
      EXPECT_NE(as_admin.error_message().find("admin"), std::string::npos)
          << as_admin.error_message();
    }
    for (const grpc::Status& s : {as_robot, as_admin}) {
      EXPECT_EQ(s.error_message().find(robot), std::string::npos) << name;
      EXPECT_EQ(s.error_message().find(admin), std::string::npos) << name;
    }
  }
}

TEST(LocalizationServiceTest, BatchesAnswerEachRequestInOrder) {
  ServiceHarness h;
  const TestPair a = MakeTestPair(), b = MakeTestPair(0.5, -0.2, -4.0);
  v1::LocalizeBatchRequest batch;
  *batch.add_requests() = PngRequest(a);
  *batch.add_requests() = PngRequest(b);
  batch.mutable_requests(1)->mutable_target()->mutable_left()->set_encoded("junk");
  *batch.add_requests() = PngRequest(b);
  grpc::ClientContext ctx;
  v1::LocalizeBatchResponse response;
  grpc::Status s = h.stub().LocalizeBatch(&ctx, batch, &response);
  ASSERT_TRUE(s.ok()) << s.error_message();
  ASSERT_EQ(response.results_size(), 3);
  for (int i : {0, 2}) {
    v1::LocalizePairResponse single;
    ASSERT_TRUE(h.LocalizePair(batch.requests(i), &single).ok());
    EXPECT_EQ(response.results(i).code(), 0);
    EXPECT_EQ(MatrixOf(response.results(i).response()), MatrixOf(single));
  }
  EXPECT_EQ(response.results(1).code(), static_cast<int>(grpc::StatusCode::INVALID_ARGUMENT));
  EXPECT_EQ(response.results(1).error_message(), "target.left: not a PNG or JPEG image");
  EXPECT_FALSE(response.results(1).has_response());

  grpc::ClientContext empty_ctx;
  v1::LocalizeBatchRequest empty;
  EXPECT_EQ(h.stub().LocalizeBatch(&empty_ctx, empty, &response).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
  grpc::ClientContext big_ctx;
  v1::LocalizeBatchRequest big;
  for (int i = 0; i < 65; ++i) big.add_requests()->set_source_keyframe_id("x");
  EXPECT_EQ(h.stub().LocalizeBatch(&big_ctx, big, &response).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

TEST(LocalizationServiceTest, MetricsCountRequestsOutcomesAndLatencies) {
  ServiceHarness h;
  const v1::LocalizePairRequest good = PngRequest(MakeTestPair());
  v1::LocalizePairResponse response;
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(h.LocalizePair(good, &response).ok());
  v1::LocalizePairRequest bad = good;
  bad.clear_target();
  EXPECT_FALSE(h.LocalizePair(bad, &response).ok());
  const std::string text = h.metrics().RenderPrometheus();
  EXPECT_NE(text.find("noctua_localizer_requests_total{method=\"LocalizePair\",code=\"OK\"} 3\n"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("noctua_localizer_requests_total{method=\"LocalizePair\",code=\"INVALID_"
                      "ARGUMENT\"} 1\n"),
            std::string::npos);
  EXPECT_NE(text.find("noctua_localizer_outcomes_total{outcome=\"localized\"} 3\n"),
            std::string::npos);
  EXPECT_NE(text.find("noctua_localizer_request_duration_seconds_bucket{method=\"LocalizePair\","
                      "le=\"+Inf\"} 4\n"),
            std::string::npos);
  EXPECT_NE(text.find("noctua_localizer_request_duration_seconds_count{method=\"LocalizePair\"} 4\n"),
            std::string::npos);
  EXPECT_NE(text.find("noctua_localizer_stage_duration_seconds_count{stage=\"disparity\"} 3\n"),
            std::string::npos);
  EXPECT_NE(text.find("noctua_localizer_model_info{method=\"sift\",model_version=\"sift@builtin\"} 1"),
            std::string::npos);
  EXPECT_NE(text.find("# TYPE noctua_localizer_request_duration_seconds histogram"),
            std::string::npos);
}

}  // namespace
}  // namespace noctua
