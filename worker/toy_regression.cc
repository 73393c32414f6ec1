#include "worker/toy_regression.h"

#include <cmath>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <torch/csrc/autograd/grad_mode.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/utils/clip_grad.h>
#include <torch/optim/adam.h>
#include <torch/utils.h>

#include "core/inference/checkpoint.h"
#include "core/inference/module_state.h"

namespace noctua {
namespace {

uint64_t Mix(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// A standard normal fixed by (seed, a, b): counter-based, so any sample can be made alone.
double Normal(int64_t seed, int64_t a, int64_t b) {
  const uint64_t base = Mix(static_cast<uint64_t>(seed) * 0x9e3779b97f4a7c15ULL + 0x632be59bd9b4e019ULL);
  const uint64_t h = Mix(base ^ Mix(static_cast<uint64_t>(a) + 0x9e3779b97f4a7c15ULL) ^
                         Mix(static_cast<uint64_t>(b) * 0xd1b54a32d192ed03ULL + 1));
  const double u1 = (static_cast<double>(h >> 11) + 0.5) / 9007199254740992.0;
  const double u2 = (static_cast<double>(Mix(h) >> 11) + 0.5) / 9007199254740992.0;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

// Teacher weights live in a reserved negative id range of the same stream.
constexpr int64_t kTeacherW1 = -1, kTeacherW2 = -2;
constexpr int kTeacherHidden = 16;

struct Net : torch::nn::Module {
  explicit Net(const ToyRegressionOptions& o) {
    int in = o.input_dim;
    for (int l = 0; l < o.layers; ++l) {
      layers->push_back(torch::nn::Linear(in, o.hidden));
      in = o.hidden;
    }
    layers->push_back(torch::nn::Linear(in, o.outputs));
    register_module("layers", layers);
    input_mean = register_buffer("input_mean", at::zeros({o.input_dim}));
  }
  at::Tensor forward(const at::Tensor& x) {
    at::Tensor h = x - input_mean;
    const size_t n = layers->size();
    for (size_t i = 0; i < n; ++i) {
      h = layers[i]->as<torch::nn::Linear>()->forward(h);
      if (i + 1 < n) h = at::tanh(h);
    }
    return h;
  }
  torch::nn::ModuleList layers;
  at::Tensor input_mean;
};

std::string FirstLine(const char* what) {
  std::string s(what);
  const auto nl = s.find('\n');
  return nl == std::string::npos ? s : s.substr(0, nl);
}

}  // namespace

void ToyRegressionOptions::VisitFields(FieldVisitor& v) {
  v.Field("input_dim", input_dim, "input features");
  v.Field("hidden", hidden, "width of each hidden layer");
  v.Field("layers", layers, "hidden layers");
  v.Field("outputs", outputs, "regression targets");
  v.Field("data_seed", data_seed, "seed of the synthetic dataset and its teacher network");
  v.Field("noise", noise, "standard deviation of the target noise");
  v.Field("momentum", momentum, "update rate of the input running mean (a buffer)");
  v.Field("freeze_first_layer_epochs", freeze_first_layer_epochs,
          "the first layer trains from this epoch on (a two-stage schedule)");
}

Status ToyRegressionOptions::Validate() const {
  if (input_dim < 1 || input_dim > 4096) return InvalidArgumentError("input_dim: must be in 1 .. 4096");
  if (hidden < 1 || hidden > 8192) return InvalidArgumentError("hidden: must be in 1 .. 8192");
  if (layers < 0 || layers > 16) return InvalidArgumentError("layers: must be in 0 .. 16");
  if (outputs < 1 || outputs > 64) return InvalidArgumentError("outputs: must be in 1 .. 64");
  if (!(noise >= 0)) return InvalidArgumentError("noise: must be >= 0");
  if (!(momentum >= 0 && momentum <= 1)) return InvalidArgumentError("momentum: must be in [0, 1]");
  if (freeze_first_layer_epochs < 0) {
    return InvalidArgumentError("freeze_first_layer_epochs: must be >= 0");
  }
  return Status::Ok();
}

void ToyRegressionData(const ToyRegressionOptions& o, const std::vector<int64_t>& ids,
                       at::Tensor* inputs, at::Tensor* targets) {
  const int64_t n = static_cast<int64_t>(ids.size());
  *inputs = at::empty({n, o.input_dim}, at::kFloat);
  *targets = at::empty({n, o.outputs}, at::kFloat);
  float* x = inputs->data_ptr<float>();
  float* y = targets->data_ptr<float>();
  std::vector<double> xi(static_cast<size_t>(o.input_dim)), h(kTeacherHidden);
  for (int64_t r = 0; r < n; ++r) {
    const int64_t id = ids[static_cast<size_t>(r)];
    for (int j = 0; j < o.input_dim; ++j) {
      // A per-feature offset gives the input a non-zero mean for the running mean to track.
      xi[j] = Normal(o.data_seed, id, j) + 0.5 * (j % 3);
      x[r * o.input_dim + j] = static_cast<float>(xi[j]);
    }
    for (int k = 0; k < kTeacherHidden; ++k) {
      double s = 0;
      for (int j = 0; j < o.input_dim; ++j) s += Normal(o.data_seed, kTeacherW1, k * 4096 + j) * xi[j];
      h[k] = std::tanh(s / std::sqrt(static_cast<double>(o.input_dim)));
    }
    for (int m = 0; m < o.outputs; ++m) {
      double s = 0;
      for (int k = 0; k < kTeacherHidden; ++k) s += Normal(o.data_seed, kTeacherW2, m * 4096 + k) * h[k];
      y[r * o.outputs + m] =
          static_cast<float>(s / std::sqrt(double{kTeacherHidden}) +
                             o.noise * Normal(o.data_seed, id, 1000000 + m));
    }
  }
}

struct ToyRegressionModel::Impl {
  ToyRegressionOptions options;
  double grad_clip_norm = 0;
  at::Device device{at::kCPU};
  std::shared_ptr<Net> net;
  std::unique_ptr<torch::optim::Adam> optimizer;
};

ToyRegressionModel::ToyRegressionModel(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ToyRegressionModel::~ToyRegressionModel() = default;

StatusOr<std::unique_ptr<ToyRegressionModel>> ToyRegressionModel::Create(
    const ToyRegressionOptions& options, double learning_rate, double grad_clip_norm, int64_t seed,
    const std::string& device) {
  NOCTUA_RETURN_IF_ERROR(options.Validate().WithContext("model_options"));
  try {
    auto impl = std::make_unique<Impl>();
    impl->options = options;
    impl->grad_clip_norm = grad_clip_norm;
    impl->device = at::Device(device);
    torch::manual_seed(static_cast<uint64_t>(seed));
    impl->net = std::make_shared<Net>(options);
    impl->net->to(impl->device);
    impl->optimizer = std::make_unique<torch::optim::Adam>(
        impl->net->parameters(), torch::optim::AdamOptions(learning_rate));
    return std::unique_ptr<ToyRegressionModel>(new ToyRegressionModel(std::move(impl)));
  } catch (const std::exception& e) {
    return InvalidArgumentError("toy-regression: " + FirstLine(e.what()));
  }
}

std::vector<at::Tensor> ToyRegressionModel::parameters() { return impl_->net->parameters(); }
std::vector<at::Tensor> ToyRegressionModel::buffers() { return impl_->net->buffers(); }

StatusOr<std::map<std::string, double>> ToyRegressionModel::ForwardBackward(
    const std::vector<int64_t>& ids, double loss_scale) {
  if (ids.empty()) return InvalidArgumentError("ForwardBackward: no samples");
  try {
    at::Tensor x, y;
    ToyRegressionData(impl_->options, ids, &x, &y);
    x = x.to(impl_->device);
    y = y.to(impl_->device);
    at::Tensor err = impl_->net->forward(x) - y;
    at::Tensor mse = (err * err).mean();
    (mse * loss_scale).backward();
    std::map<std::string, double> out;
    {
      at::NoGradGuard no_grad;
      out["mse"] = mse.item<double>();
      out["mae"] = err.abs().mean().item<double>();
      const double m = impl_->options.momentum;
      impl_->net->input_mean.mul_(1 - m).add_(x.mean(0), m);
    }
    return out;
  } catch (const std::exception& e) {
    return InternalError("toy-regression forward/backward: " + FirstLine(e.what()));
  }
}

Status ToyRegressionModel::OptimizerStep() {
  try {
    if (impl_->grad_clip_norm > 0) {
      torch::nn::utils::clip_grad_norm_(impl_->net->parameters(), impl_->grad_clip_norm);
    }
    impl_->optimizer->step();
    return Status::Ok();
  } catch (const std::exception& e) {
    return InternalError("toy-regression step: " + FirstLine(e.what()));
  }
}

void ToyRegressionModel::ZeroGrad() { impl_->optimizer->zero_grad(); }

Status ToyRegressionModel::BeginEpoch(int64_t epoch) {
  const bool train_first = epoch >= impl_->options.freeze_first_layer_epochs;
  for (auto& p : impl_->net->layers[0]->parameters()) p.set_requires_grad(train_first);
  return Status::Ok();
}

Status ToyRegressionModel::Save(const std::string& path, int64_t epoch, int64_t global_step) {
  Checkpoint ck;
  ck.meta.method = "toy-regression";
  ck.meta.epoch = epoch;
  ck.meta.step = global_step;
  SaveModuleState(*impl_->net, "model", &ck);
  SaveAdamState(*impl_->optimizer, "optim", &ck);
  return WriteCheckpoint(path, ck);
}

Status ToyRegressionModel::Load(const std::string& path, int64_t* epoch, int64_t* global_step) {
  NOCTUA_ASSIGN_OR_RETURN(Checkpoint ck, ReadCheckpoint(path));
  if (ck.meta.method != "toy-regression") {
    return InvalidArgumentError(path + ": a '" + ck.meta.method + "' checkpoint, not toy-regression");
  }
  NOCTUA_RETURN_IF_ERROR(LoadModuleState("model", ck, impl_->net.get()));
  NOCTUA_RETURN_IF_ERROR(LoadAdamState("optim", ck, impl_->optimizer.get()));
  *epoch = ck.meta.epoch;
  *global_step = ck.meta.step;
  return Status::Ok();
}

}  // namespace noctua
