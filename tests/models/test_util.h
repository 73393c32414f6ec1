// Helpers shared by the models tests: seeded random tensors and closeness checks.
#ifndef NOCTUA_TESTS_MODELS_TEST_UTIL_H_
#define NOCTUA_TESTS_MODELS_TEST_UTIL_H_

#include <string>

#include <ATen/ATen.h>
#include <ATen/CPUGeneratorImpl.h>
#include <gtest/gtest.h>

namespace noctua::testing {

inline at::Generator Gen(uint64_t seed) { return at::make_generator<at::CPUGeneratorImpl>(seed); }

// Standard normal values, seeded.
inline at::Tensor Randn(at::IntArrayRef sizes, uint64_t seed, at::ScalarType t = at::kFloat) {
  at::Tensor x = at::empty(sizes, at::TensorOptions().dtype(t));
  at::Generator g = Gen(seed);
  x.normal_(0.0, 1.0, g);
  return x;
}

// Uniform [lo, hi), seeded.
inline at::Tensor Rand(at::IntArrayRef sizes, uint64_t seed, double lo = 0.0, double hi = 1.0,
                       at::ScalarType t = at::kFloat) {
  at::Tensor x = at::empty(sizes, at::TensorOptions().dtype(t));
  at::Generator g = Gen(seed);
  x.uniform_(lo, hi, g);
  return x;
}

inline double MaxAbsDiff(const at::Tensor& a, const at::Tensor& b) {
  return (a.detach().to(at::kDouble) - b.detach().to(at::kDouble)).abs().max().item<double>();
}

inline bool AllFinite(const at::Tensor& t) { return at::isfinite(t).all().item<bool>(); }

}  // namespace noctua::testing

#define EXPECT_TENSOR_NEAR(a, b, tol)                                                   \
  do {                                                                                  \
    ASSERT_TRUE((a).sizes().equals((b).sizes()));                                       \
    EXPECT_LE(::noctua::testing::MaxAbsDiff((a), (b)), (tol));                          \
  } while (false)

#endif  // NOCTUA_TESTS_MODELS_TEST_UTIL_H_
