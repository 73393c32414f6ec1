#include "core/util/cancellation.h"

#include <utility>

#include <fmt/format.h>

namespace noctua {
namespace {

thread_local const Cancellation* current = nullptr;

}  // namespace

Cancellation::Cancellation(Clock::time_point deadline, std::function<bool()> cancelled,
                           std::string why)
    : deadline_(deadline), cancelled_(std::move(cancelled)), why_(std::move(why)) {}

Status Cancellation::Check(std::string_view stage) const {
  if (cancelled_ && cancelled_()) {
    return CancelledError(fmt::format("{}: abandoned, {}", stage, why_));
  }
  if (Clock::now() >= deadline_) {
    return DeadlineExceededError(fmt::format("{}: abandoned, the deadline passed", stage));
  }
  return Status::Ok();
}

CancellationScope::CancellationScope(const Cancellation* cancellation) : previous_(current) {
  current = cancellation;
}

CancellationScope::~CancellationScope() { current = previous_; }

Status CheckCancelled(std::string_view stage) {
  return current == nullptr ? Status::Ok() : current->Check(stage);
}

}  // namespace noctua
