#include "core/data/loader.h"

#include <ATen/ops/empty.h>
#include <fmt/format.h>

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <exception>
#include <map>
#include <mutex>
#include <random>
#include <thread>

#include "core/data/disparity.h"
#include "core/data/image_codec.h"

namespace noctua {

std::vector<size_t> EpochOrder(size_t n, bool shuffle, int64_t seed, int64_t epoch) {
  std::vector<size_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = i;
  if (!shuffle || n < 2) return order;
  // seed_seq's mixing is fixed by the standard, so the order is the same everywhere.
  const uint64_t s = static_cast<uint64_t>(seed), e = static_cast<uint64_t>(epoch);
  std::seed_seq seq{static_cast<uint32_t>(s), static_cast<uint32_t>(s >> 32),
                    static_cast<uint32_t>(e), static_cast<uint32_t>(e >> 32)};
  std::mt19937_64 rng(seq);
  for (size_t i = n - 1; i > 0; --i) std::swap(order[i], order[UniformIndex(i + 1, rng)]);
  return order;
}

class PairLoader::Impl {
 public:
  Impl(UtiasLayout layout, DatasetCalibration calibration, std::vector<Sample> samples,
       const LoaderOptions& options, DisparityCache cache)
      : layout_(std::move(layout)),
        calibration_(std::move(calibration)),
        samples_(std::move(samples)),
        options_(options),
        cache_(std::move(cache)) {
    const int64_t n = static_cast<int64_t>(samples_.size());
    num_batches_ = options_.drop_last ? n / options_.batch_size
                                      : (n + options_.batch_size - 1) / options_.batch_size;
    SetEpochLocked(0);
    for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this] { WorkLoop(); });
  }

  ~Impl() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
    }
    work_cv_.notify_all();
    for (std::thread& t : workers_) t.join();
  }

  void StartEpoch(int64_t epoch) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      SetEpochLocked(epoch);
    }
    work_cv_.notify_all();
  }

  StatusOr<std::optional<PairBatch>> Next() {
    std::unique_lock<std::mutex> lock(mu_);
    if (next_consume_ >= num_batches_) return std::optional<PairBatch>();
    if (workers_.empty()) {  // workers = 0: build on the caller's thread
      const int64_t batch = next_consume_++;
      std::vector<size_t> indices = BatchIndicesLocked(batch);
      lock.unlock();
      NOCTUA_ASSIGN_OR_RETURN(PairBatch b, Read(indices));
      return std::optional<PairBatch>(std::move(b));
    }
    ready_cv_.wait(lock, [this] { return ready_.count(next_consume_) > 0; });
    auto node = ready_.extract(next_consume_);
    ++next_consume_;
    lock.unlock();
    work_cv_.notify_all();
    if (!node.mapped().ok()) return node.mapped().status();
    return std::optional<PairBatch>(std::move(node.mapped()).value());
  }

  // Builds the batch of samples_[indices] on the calling thread. Safe to call concurrently.
  StatusOr<PairBatch> Read(const std::vector<size_t>& indices) {
    for (size_t i : indices) {
      if (i >= samples_.size()) {
        return OutOfRangeError(fmt::format("loader: sample index {} of {} samples", i,
                                           samples_.size()));
      }
    }
    try {
      return Build(indices);
    } catch (const std::exception& e) {  // torch allocation errors must not escape
      return InternalError(fmt::format("loader: {}", e.what()));
    }
  }

  int64_t num_batches() const { return num_batches_; }
  size_t num_samples() const { return samples_.size(); }
  std::atomic<int64_t> hits{0};
  std::atomic<int64_t> misses{0};

 private:
  void SetEpochLocked(int64_t epoch) {
    ++generation_;
    order_ = EpochOrder(samples_.size(), options_.shuffle, options_.seed, epoch);
    next_build_ = 0;
    next_consume_ = 0;
    ready_.clear();
  }

  std::vector<size_t> BatchIndicesLocked(int64_t batch) const {
    const size_t begin = static_cast<size_t>(batch) * options_.batch_size;
    const size_t end = std::min(samples_.size(), begin + options_.batch_size);
    return std::vector<size_t>(order_.begin() + begin, order_.begin() + end);
  }

  void WorkLoop() {
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      work_cv_.wait(lock, [this] {
        return stop_ || (next_build_ < num_batches_ &&
                         next_build_ < next_consume_ + options_.prefetch_batches);
      });
      if (stop_) return;
      const int64_t batch = next_build_++;
      const int64_t generation = generation_;
      std::vector<size_t> indices = BatchIndicesLocked(batch);
      lock.unlock();
      StatusOr<PairBatch> result = Read(indices);
      if (!result.ok()) result = result.status().WithContext(fmt::format("loader: batch {}", batch));
      lock.lock();
      if (generation == generation_) {
        ready_.emplace(batch, std::move(result));
        ready_cv_.notify_all();
      }
    }
  }

  StatusOr<Image> Load(VertexId v, StereoSide side) const {
    NOCTUA_ASSIGN_OR_RETURN(Image image, ReadImageFile(layout_.ImagePath(v, side), 3));
    if (image.width() != calibration_.width || image.height() != calibration_.height) {
      return InvalidArgumentError(fmt::format(
          "{}: image is {} x {}, the calibration says {} x {}", layout_.ImagePath(v, side),
          image.width(), image.height(), calibration_.width, calibration_.height));
    }
    return image;
  }

  // HWC uint8 -> CHW float32 in [0, 1].
  static void ToChw(const Image& image, float* dst) {
    const size_t plane = static_cast<size_t>(image.width()) * image.height();
    const uint8_t* src = image.data();
    constexpr float kScale = 1.0f / 255.0f;
    for (size_t i = 0; i < plane; ++i, src += 3) {
      dst[i] = src[0] * kScale;
      dst[plane + i] = src[1] * kScale;
      dst[2 * plane + i] = src[2] * kScale;
    }
  }

  StatusOr<FloatImage> Disparity(const Image& left, const Image& right) {
    bool hit = false;
    NOCTUA_ASSIGN_OR_RETURN(FloatImage d, cache_.Get(left, right, &hit));
    if (!cache_.directory().empty()) (hit ? hits : misses) += 1;
    return d;
  }

  Status FillOne(const Sample& s, int64_t i, PairBatch* b) {
    const int64_t h = calibration_.height, w = calibration_.width;
    const int64_t image_floats = 3 * h * w, disparity_floats = h * w;
    struct Side {
      VertexId v;
      at::Tensor* left;
      at::Tensor* right;
      at::Tensor* disparity;
    };
    for (const Side& side :
         {Side{s.source, &b->source_left, &b->source_right, &b->source_disparity},
          Side{s.target, &b->target_left, &b->target_right, &b->target_disparity}}) {
      NOCTUA_ASSIGN_OR_RETURN(Image left, Load(side.v, StereoSide::kLeft));
      NOCTUA_ASSIGN_OR_RETURN(Image right, Load(side.v, StereoSide::kRight));
      NOCTUA_ASSIGN_OR_RETURN(FloatImage disparity, Disparity(left, right));
      ToChw(left, side.left->data_ptr<float>() + i * image_floats);
      if (options_.load_right) ToChw(right, side.right->data_ptr<float>() + i * image_floats);
      std::copy(disparity.data(), disparity.data() + disparity_floats,
                side.disparity->data_ptr<float>() + i * disparity_floats);
    }
    const StereoCalibration& c = calibration_.stereo;
    double* calib = b->calibration.data_ptr<double>() + i * 5;
    calib[0] = c.fu;
    calib[1] = c.fv;
    calib[2] = c.cu;
    calib[3] = c.cv;
    calib[4] = c.baseline;
    const std::array<double, 16> T = s.T_ts.se3().RowMajor();
    std::copy(T.begin(), T.end(), b->T_ts.data_ptr<double>() + i * 16);
    b->sample_ids.data_ptr<int64_t>()[i] = s.id;
    return Status::Ok();
  }

  StatusOr<PairBatch> Build(const std::vector<size_t>& indices) {
    const int64_t n = static_cast<int64_t>(indices.size());
    const int64_t h = calibration_.height, w = calibration_.width;
    const auto f32 = at::TensorOptions().dtype(at::kFloat);
    const auto f64 = at::TensorOptions().dtype(at::kDouble);
    PairBatch b;
    b.source_left = at::empty({n, 3, h, w}, f32);
    b.target_left = at::empty({n, 3, h, w}, f32);
    if (options_.load_right) {
      b.source_right = at::empty({n, 3, h, w}, f32);
      b.target_right = at::empty({n, 3, h, w}, f32);
    }
    b.source_disparity = at::empty({n, h, w}, f32);
    b.target_disparity = at::empty({n, h, w}, f32);
    b.calibration = at::empty({n, 5}, f64);
    b.T_ts = at::empty({n, 4, 4}, f64);
    b.sample_ids = at::empty({n}, at::TensorOptions().dtype(at::kLong));
    for (int64_t i = 0; i < n; ++i) {
      const Sample& s = samples_[indices[i]];
      b.samples.push_back(s);
      NOCTUA_RETURN_IF_ERROR(FillOne(s, i, &b).WithContext(
          fmt::format("sample {} ({} -> {})", s.id, ToString(s.source), ToString(s.target))));
    }
    return b;
  }

  const UtiasLayout layout_;
  const DatasetCalibration calibration_;
  const std::vector<Sample> samples_;
  const LoaderOptions options_;
  const DisparityCache cache_;
  int64_t num_batches_ = 0;

  std::mutex mu_;
  std::condition_variable work_cv_;   // workers: a batch to build, or stop
  std::condition_variable ready_cv_;  // consumer: a batch is ready
  int64_t generation_ = 0;            // bumped by every StartEpoch
  std::vector<size_t> order_;
  int64_t next_build_ = 0;
  int64_t next_consume_ = 0;
  std::map<int64_t, StatusOr<PairBatch>> ready_;
  bool stop_ = false;
  std::vector<std::thread> workers_;
};

StatusOr<std::unique_ptr<PairLoader>> PairLoader::Create(const UtiasDataset& dataset,
                                                         std::vector<Sample> samples,
                                                         const LoaderOptions& options,
                                                         const SgbmOptions& sgbm) {
  NOCTUA_RETURN_IF_ERROR(options.Validate());
  if (samples.empty()) return InvalidArgumentError("loader: no samples");
  for (const Sample& s : samples) {
    for (VertexId v : {s.source, s.target}) {
      const RunData* run = dataset.FindRun(v.run);
      if (run == nullptr || !std::binary_search(run->poses.begin(), run->poses.end(), v.pose)) {
        return NotFoundError(fmt::format("loader: sample {} names vertex {}, which {} lacks", s.id,
                                         ToString(v), dataset.layout.root()));
      }
    }
  }
  NOCTUA_ASSIGN_OR_RETURN(DisparityCache cache,
                          DisparityCache::Open(options.disparity_cache, sgbm));
  return std::unique_ptr<PairLoader>(new PairLoader(std::make_unique<Impl>(
      dataset.layout, dataset.calibration, std::move(samples), options, std::move(cache))));
}

PairLoader::PairLoader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
PairLoader::~PairLoader() = default;
void PairLoader::StartEpoch(int64_t epoch) { impl_->StartEpoch(epoch); }
StatusOr<std::optional<PairBatch>> PairLoader::Next() { return impl_->Next(); }
StatusOr<PairBatch> PairLoader::Read(const std::vector<size_t>& indices) {
  return impl_->Read(indices);
}
int64_t PairLoader::batches_per_epoch() const { return impl_->num_batches(); }
size_t PairLoader::num_samples() const { return impl_->num_samples(); }
int64_t PairLoader::cache_hits() const { return impl_->hits.load(); }
int64_t PairLoader::cache_misses() const { return impl_->misses.load(); }

}  // namespace noctua
