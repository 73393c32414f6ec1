#include "core/models/device_name.h"

#include <gtest/gtest.h>
#include <torch/cuda.h>

namespace noctua {
namespace {

TEST(DeviceNameTest, ParsesCpu) {
  StatusOr<c10::Device> d = ParseDevice("cpu");
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_TRUE(d->is_cpu());
}

TEST(DeviceNameTest, RefusesWhatTorchCannotParseNamingTheField) {
  for (const char* bad : {"", "gpu", "cuda:", "cuda:x", "cpu0"}) {
    StatusOr<c10::Device> d = ParseDevice(bad, "models.device");
    ASSERT_FALSE(d.ok()) << bad;
    EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(d.status().message().find("models.device"), std::string::npos) << d.status();
  }
}

TEST(DeviceNameTest, RefusesDeviceTypesNoctuaDoesNotRun) {
  StatusOr<c10::Device> d = ParseDevice("meta");
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument);
}

TEST(DeviceNameTest, CudaNeedsADeviceThatExists) {
  const int64_t count = torch::cuda::is_available() ? torch::cuda::device_count() : 0;
  StatusOr<c10::Device> d = ParseDevice("cuda:" + std::to_string(count));
  ASSERT_FALSE(d.ok());
  EXPECT_EQ(d.status().code(), StatusCode::kFailedPrecondition);
  if (count == 0) {
    EXPECT_EQ(ParseDevice("cuda").status().code(), StatusCode::kFailedPrecondition);
  } else {
    EXPECT_TRUE(ParseDevice("cuda:0").ok());
  }
}

}  // namespace
}  // namespace noctua
