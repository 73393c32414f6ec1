#include "core/util/cancellation.h"

#include <atomic>
#include <thread>

#include <gtest/gtest.h>

namespace noctua {
namespace {

using Clock = Cancellation::Clock;

TEST(CancellationTest, WithoutAScopeNothingIsEverCancelled) {
  EXPECT_TRUE(CheckCancelled("anything").ok());
}

TEST(CancellationTest, APassedDeadlineAndACancelledCallerNameTheStage) {
  const Cancellation late(Clock::now() - std::chrono::seconds(1), {}, "unused");
  {
    CancellationScope scope(&late);
    const Status s = CheckCancelled("disparity");
    EXPECT_EQ(s.code(), StatusCode::kDeadlineExceeded);
    EXPECT_EQ(s.message(), "disparity: abandoned, the deadline passed");
  }
  EXPECT_TRUE(CheckCancelled("disparity").ok());  // the scope ended

  std::atomic<bool> gone{false};
  const Cancellation client(Clock::time_point::max(), [&gone] { return gone.load(); },
                            "the client went away");
  CancellationScope scope(&client);
  EXPECT_TRUE(CheckCancelled("networks").ok());
  gone = true;
  const Status s = CheckCancelled("networks");
  EXPECT_EQ(s.code(), StatusCode::kCancelled);
  EXPECT_EQ(s.message(), "networks: abandoned, the client went away");
}

TEST(CancellationTest, ScopesNestAndBelongToTheirThread) {
  const Cancellation late(Clock::now() - std::chrono::seconds(1), {}, "");
  const Cancellation never(Clock::time_point::max(), {}, "");
  CancellationScope outer(&late);
  {
    CancellationScope inner(&never);
    EXPECT_TRUE(CheckCancelled("inner").ok());
    Status other_thread = InternalError("not run");
    std::thread([&] { other_thread = CheckCancelled("elsewhere"); }).join();
    EXPECT_TRUE(other_thread.ok());  // no scope on that thread
  }
  EXPECT_EQ(CheckCancelled("outer").code(), StatusCode::kDeadlineExceeded);
  {
    CancellationScope none(nullptr);  // shared work opts out
    EXPECT_TRUE(CheckCancelled("shared").ok());
  }
  EXPECT_EQ(CheckCancelled("outer").code(), StatusCode::kDeadlineExceeded);
}

}  // namespace
}  // namespace noctua
