#include "core/inference/module_state.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/linear.h>

namespace noctua {
namespace {

struct Net : torch::nn::Module {
  Net() {
    fc1 = register_module("fc1", torch::nn::Linear(4, 8));
    bn = register_module("bn", torch::nn::BatchNorm1d(8));
    fc2 = register_module("fc2", torch::nn::Linear(8, 2));
  }
  at::Tensor forward(const at::Tensor& x) { return fc2->forward(bn->forward(fc1->forward(x)).relu()); }
  torch::nn::Linear fc1{nullptr}, fc2{nullptr};
  torch::nn::BatchNorm1d bn{nullptr};
};

void TrainSteps(Net& net, torch::optim::Adam& opt, int steps, int seed) {
  at::manual_seed(seed);
  for (int i = 0; i < steps; ++i) {
    const at::Tensor x = at::randn({16, 4});
    const at::Tensor loss = (net.forward(x) - x.narrow(1, 0, 2)).pow(2).mean();
    opt.zero_grad();
    loss.backward();
    opt.step();
  }
}

TEST(ModuleStateTest, ResumeReproducesTrainingBitForBit) {
  at::manual_seed(1);
  Net a;
  torch::optim::Adam opt_a(a.parameters(), torch::optim::AdamOptions(1e-2));
  TrainSteps(a, opt_a, 3, 10);
  Checkpoint ck;
  SaveModuleState(a, "net", &ck);
  SaveAdamState(opt_a, "adam", &ck);
  TrainSteps(a, opt_a, 2, 20);

  at::manual_seed(99);  // different initialisation: everything must come from the checkpoint
  Net b;
  torch::optim::Adam opt_b(b.parameters(), torch::optim::AdamOptions(1e-2));
  ASSERT_TRUE(LoadModuleState("net", ck, &b).ok());
  ASSERT_TRUE(LoadAdamState("adam", ck, &opt_b).ok());
  TrainSteps(b, opt_b, 2, 20);

  const auto pa = a.named_parameters(), pb = b.named_parameters();
  for (const auto& p : pa) EXPECT_TRUE(at::equal(p.value(), pb[p.key()])) << p.key();
  const auto ba = a.named_buffers(), bb = b.named_buffers();
  for (const auto& p : ba) EXPECT_TRUE(at::equal(p.value(), bb[p.key()])) << p.key();
  EXPECT_TRUE(HasModuleState("net", ck));
  EXPECT_FALSE(HasModuleState("ne", ck));
}

TEST(ModuleStateTest, StrictLoadNamesTheTensorAndLeavesModuleUnchanged) {
  Net a;
  Checkpoint ck;
  SaveModuleState(a, "net", &ck);
  Net b;
  const at::Tensor before = b.fc1->weight.clone();

  Checkpoint wrong_shape = ck;
  wrong_shape.tensors["net.fc2.weight"] = at::zeros({3, 8});
  Status s = LoadModuleState("net", wrong_shape, &b);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("net.fc2.weight has shape [3, 8], model wants [2, 8]"),
            std::string::npos)
      << s;
  EXPECT_TRUE(at::equal(b.fc1->weight, before));  // nothing copied

  Checkpoint missing = ck;
  missing.tensors.erase("net.bn.running_mean");
  s = LoadModuleState("net", missing, &b);
  EXPECT_NE(s.message().find("lacks tensor net.bn.running_mean"), std::string::npos) << s;

  Checkpoint extra = ck;
  extra.tensors["net.fc3.weight"] = at::zeros({1});
  s = LoadModuleState("net", extra, &b);
  EXPECT_NE(s.message().find("net.fc3.weight has no place"), std::string::npos) << s;
  EXPECT_TRUE(at::equal(b.fc1->weight, before));
}

}  // namespace
}  // namespace noctua
