// BatchPrefetcher: hinted reads run on its thread, in order, one at a time; Take returns the
// batch of the ids it is asked for whatever was hinted; errors and exceptions of a read reach
// Take. And the training loop hints exactly the micro-batches it then trains, in order.
#include "core/train/batch_prefetcher.h"

#include <atomic>
#include <chrono>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "core/train/training_loop.h"

namespace noctua {
namespace {

// A reader whose batch names its indices (sample_ids), which records the thread of every read,
// fails for index 666, throws for 777, and checks that no two reads overlap.
class FakeReader {
 public:
  StatusOr<PairBatch> Read(const std::vector<size_t>& indices) {
    if (in_flight_.fetch_add(1) != 0) overlapped_ = true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    {
      std::lock_guard<std::mutex> lock(mu_);
      threads_.push_back(std::this_thread::get_id());
      reads_.push_back(indices);
    }
    in_flight_.fetch_sub(1);
    for (size_t i : indices) {
      if (i == 666) return DataLossError("pair 666 is corrupt");
      if (i == 777) throw std::runtime_error("decoder crashed");
    }
    PairBatch b;
    std::vector<int64_t> ids(indices.begin(), indices.end());
    b.sample_ids = at::tensor(ids, at::kLong);
    return b;
  }
  BatchPrefetcher::ReadFn Fn() {
    return [this](const std::vector<size_t>& i) { return Read(i); };
  }
  std::vector<std::thread::id> threads() {
    std::lock_guard<std::mutex> lock(mu_);
    return threads_;
  }
  std::vector<std::vector<size_t>> reads() {
    std::lock_guard<std::mutex> lock(mu_);
    return reads_;
  }
  bool overlapped() const { return overlapped_; }

 private:
  std::atomic<int> in_flight_{0};
  std::atomic<bool> overlapped_{false};
  std::mutex mu_;
  std::vector<std::thread::id> threads_;
  std::vector<std::vector<size_t>> reads_;
};

std::vector<int64_t> Ids(const StatusOr<PairBatch>& b) {
  EXPECT_TRUE(b.ok()) << b.status().ToString();
  if (!b.ok()) return {};
  const at::Tensor t = b->sample_ids.contiguous();
  return std::vector<int64_t>(t.data_ptr<int64_t>(), t.data_ptr<int64_t>() + t.numel());
}

TEST(BatchPrefetcherTest, HintedBatchesAreReadAheadOnItsThreadInOrder) {
  FakeReader reader;
  BatchPrefetcher p(reader.Fn());
  p.Hint({1, 2});
  p.Hint({3});
  EXPECT_EQ(Ids(p.Take({1, 2})), (std::vector<int64_t>{1, 2}));
  p.Hint({4, 5});
  EXPECT_EQ(Ids(p.Take({3})), (std::vector<int64_t>{3}));
  EXPECT_EQ(Ids(p.Take({4, 5})), (std::vector<int64_t>{4, 5}));
  EXPECT_EQ(p.served_from_queue(), 3);
  EXPECT_EQ(p.read_on_caller(), 0);
  EXPECT_EQ(reader.reads(), (std::vector<std::vector<size_t>>{{1, 2}, {3}, {4, 5}}));
  for (std::thread::id t : reader.threads()) EXPECT_NE(t, std::this_thread::get_id());
  EXPECT_FALSE(reader.overlapped());
}

TEST(BatchPrefetcherTest, AWrongOrMissingHintStillReturnsTheBatchAskedFor) {
  FakeReader reader;
  BatchPrefetcher p(reader.Fn());
  EXPECT_EQ(Ids(p.Take({9})), (std::vector<int64_t>{9}));  // nothing hinted
  p.Hint({1});
  p.Hint({2});
  // Asked for 2 first: the queued 1 and 2 are dropped (after the read in progress), 2 is
  // read on this thread, never two reads at once.
  EXPECT_EQ(Ids(p.Take({2})), (std::vector<int64_t>{2}));
  EXPECT_EQ(Ids(p.Take({1})), (std::vector<int64_t>{1}));
  EXPECT_EQ(p.served_from_queue(), 0);
  EXPECT_EQ(p.read_on_caller(), 3);
  EXPECT_FALSE(reader.overlapped());
  const std::vector<std::thread::id> threads = reader.threads();
  EXPECT_EQ(threads.back(), std::this_thread::get_id());
}

TEST(BatchPrefetcherTest, HintsBeyondTheQueueBoundAreIgnored) {
  FakeReader reader;
  BatchPrefetcher p(reader.Fn(), /*max_queued=*/2);
  p.Hint({1});
  p.Hint({2});
  p.Hint({3});  // ignored: two queued
  EXPECT_EQ(Ids(p.Take({1})), (std::vector<int64_t>{1}));
  EXPECT_EQ(Ids(p.Take({2})), (std::vector<int64_t>{2}));
  EXPECT_EQ(Ids(p.Take({3})), (std::vector<int64_t>{3}));
  EXPECT_EQ(p.served_from_queue(), 2);
  EXPECT_EQ(p.read_on_caller(), 1);
}

TEST(BatchPrefetcherTest, AFailedOrThrowingReadReachesTake) {
  FakeReader reader;
  BatchPrefetcher p(reader.Fn());
  p.Hint({666});
  p.Hint({777});
  StatusOr<PairBatch> bad = p.Take({666});
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().ToString().find("pair 666 is corrupt"), std::string::npos);
  StatusOr<PairBatch> threw = p.Take({777});
  ASSERT_FALSE(threw.ok());
  EXPECT_NE(threw.status().ToString().find("decoder crashed"), std::string::npos);
  StatusOr<PairBatch> threw_here = p.Take({777});  // on the caller's thread too
  ASSERT_FALSE(threw_here.ok());
  EXPECT_EQ(Ids(p.Take({5})), (std::vector<int64_t>{5}));  // and it goes on
}

TEST(BatchPrefetcherTest, DestroyedWithReadsQueued) {
  FakeReader reader;
  {
    BatchPrefetcher p(reader.Fn());
    p.Hint({1});
    p.Hint({2});
  }  // waits for the read in progress; the other is dropped
  EXPECT_LE(reader.reads().size(), 2u);
  EXPECT_FALSE(reader.overlapped());
}

// A model that records the loop's hints and forward passes (no tensors).
class RecordingModel : public DataParallelModel {
 public:
  std::vector<at::Tensor> parameters() override { return {}; }
  std::vector<at::Tensor> buffers() override { return {}; }
  std::vector<std::string> LossNames() const override { return {"total"}; }
  StatusOr<std::map<std::string, double>> ForwardBackward(const std::vector<int64_t>& ids,
                                                          double) override {
    trained.push_back(ids);
    // Every micro-batch was hinted before it trains, and at most one ahead of it.
    EXPECT_GE(hinted.size(), trained.size());
    EXPECT_LE(hinted.size(), trained.size() + 1);
    return std::map<std::string, double>{{"total", 1.0}};
  }
  void Prefetch(const std::vector<int64_t>& ids) override { hinted.push_back(ids); }
  Status OptimizerStep() override { return Status::Ok(); }
  void ZeroGrad() override {}
  Status Save(const std::string&, int64_t, int64_t) override { return Status::Ok(); }
  Status Load(const std::string&, int64_t*, int64_t*) override { return Status::Ok(); }
  std::vector<std::vector<int64_t>> hinted, trained;
};

class NoSink : public CheckpointSink {
 public:
  StatusOr<bool> Save(DataParallelModel&, const CheckpointPoint&, bool) override { return false; }
};

TEST(TrainingLoopPrefetchTest, TheLoopHintsExactlyTheMicroBatchesItTrainsInOrder) {
  // 10 samples, batch 4: steps of 4, 4, 2 per epoch, micro-batches of 3; two epochs, and a
  // budget that ends the second epoch after its first step.
  for (int64_t stop_after : {0, 4}) {
    RecordingModel model;
    ScheduleStepPlan plan(TrainSchedule{10, 4, 2}, /*seed=*/3, /*world_size=*/1, /*rank=*/0,
                          /*micro_batch_size=*/3);
    Collective none;
    NoSink sink;
    TrainingLoopOptions o;
    o.epochs = 2;
    o.steps_per_epoch = 3;
    o.stop_after = stop_after;
    const TrainingLoopResult r = RunTrainingLoop(model, plan, none, sink, o);
    ASSERT_EQ(r.end, TrainingLoopResult::End::kFinished) << r.status.ToString();
    EXPECT_EQ(model.trained.size(), stop_after == 0 ? 10u : 7u);  // 2+2+1 micro-batches an epoch
    EXPECT_EQ(model.hinted, model.trained) << "stop_after " << stop_after;
  }
}

}  // namespace
}  // namespace noctua
