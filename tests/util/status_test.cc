#include "core/util/status.h"

#include <memory>

#include <gtest/gtest.h>

namespace noctua {
namespace {

TEST(StatusTest, OkAndErrors) {
  EXPECT_TRUE(Status().ok());
  EXPECT_EQ(Status().ToString(), "OK");
  const Status s = InvalidArgumentError("calibration.fu: must be > 0");
  EXPECT_FALSE(s.ok());
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.ToString(), "INVALID_ARGUMENT: calibration.fu: must be > 0");
  EXPECT_EQ(s.WithContext("request.source").message(),
            "request.source: calibration.fu: must be > 0");
  EXPECT_TRUE(Status().WithContext("x").ok());
  EXPECT_EQ(Status(StatusCode::kOk, "ignored").message(), "");
}

TEST(StatusTest, CodesMatchGrpcNumbering) {
  // proto/convert relies on the numbers being gRPC's canonical codes.
  EXPECT_EQ(static_cast<int>(StatusCode::kInvalidArgument), 3);
  EXPECT_EQ(static_cast<int>(StatusCode::kResourceExhausted), 8);
  EXPECT_EQ(static_cast<int>(StatusCode::kUnauthenticated), 16);
  EXPECT_EQ(StatusCodeName(StatusCode::kDeadlineExceeded), "DEADLINE_EXCEEDED");
}

StatusOr<int> Half(int x) {
  if (x % 2) return InvalidArgumentError("odd");
  return x / 2;
}

Status UseMacros(int x, int* out) {
  NOCTUA_ASSIGN_OR_RETURN(int h, Half(x));
  NOCTUA_RETURN_IF_ERROR(h > 10 ? OutOfRangeError("big") : Status::Ok());
  *out = h;
  return Status::Ok();
}

TEST(StatusOrTest, ValueOrErrorAndMacros) {
  StatusOr<int> a = Half(8);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(*a, 4);
  StatusOr<int> b = Half(3);
  EXPECT_FALSE(b.ok());
  EXPECT_EQ(b.value_or(-1), -1);
  int out = 0;
  EXPECT_TRUE(UseMacros(8, &out).ok());
  EXPECT_EQ(out, 4);
  EXPECT_EQ(UseMacros(3, &out).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(UseMacros(40, &out).code(), StatusCode::kOutOfRange);
  // An OK status is not a value.
  StatusOr<int> c{Status::Ok()};
  EXPECT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kInternal);
}

TEST(StatusOrTest, MoveOnlyValues) {
  StatusOr<std::unique_ptr<int>> p = std::make_unique<int>(5);
  ASSERT_TRUE(p.ok());
  std::unique_ptr<int> taken = std::move(p).value();
  EXPECT_EQ(*taken, 5);
}

TEST(StatusOrDeathTest, ValueOfErrorAborts) {
  StatusOr<int> b = Half(3);
  EXPECT_DEATH((void)b.value(), "odd");
}

}  // namespace
}  // namespace noctua
