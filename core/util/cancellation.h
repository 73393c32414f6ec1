// Cooperative cancellation of long computations: a request whose deadline passed, whose
// client went away, or a server past its shutdown grace.
//
// Whoever owns a piece of work (the LocalizePair service, for one request) installs a
// CancellationScope on the thread that does it. Long stages call CheckCancelled("stage")
// between their steps and inside their loops, and return its status instead of finishing
// work nobody will read: DEADLINE_EXCEEDED or CANCELLED, naming the stage. Without a scope
// CheckCancelled is always OK and costs one thread-local read, so the tools and training,
// which never cancel, pay nothing.
//
// A thread-local scope rather than a parameter, the way c10::NoGradGuard sets autograd's
// mode: the pipeline's interfaces (Localizer, the matchers, RANSAC) are shared by callers
// that never cancel, and a stage deep inside them needs no plumbing to take part.
// Work a thread hands to another thread (a shared match batch) runs under that thread's
// scope, not the caller's.
#ifndef NOCTUA_CORE_UTIL_CANCELLATION_H_
#define NOCTUA_CORE_UTIL_CANCELLATION_H_

#include <chrono>
#include <functional>
#include <string>
#include <string_view>

#include "core/util/status.h"

namespace noctua {

class Cancellation {
 public:
  using Clock = std::chrono::steady_clock;

  // Cancelled once `deadline` has passed, or as soon as `cancelled` returns true (it is
  // called from the working thread and must be cheap and thread-safe; empty: never).
  // `why` completes the CANCELLED message ("the client cancelled the request").
  Cancellation(Clock::time_point deadline, std::function<bool()> cancelled, std::string why);

  // OK, or DEADLINE_EXCEEDED / CANCELLED saying that `stage` was abandoned.
  Status Check(std::string_view stage) const;
  Clock::time_point deadline() const { return deadline_; }

 private:
  Clock::time_point deadline_;
  std::function<bool()> cancelled_;
  std::string why_;
};

// Installs `cancellation` (not owned; it must outlive the scope) for this thread until the
// scope ends; scopes nest, the innermost one counts.
class CancellationScope {
 public:
  explicit CancellationScope(const Cancellation* cancellation);
  ~CancellationScope();
  CancellationScope(const CancellationScope&) = delete;
  CancellationScope& operator=(const CancellationScope&) = delete;

 private:
  const Cancellation* previous_;
};

// The innermost scope's verdict for this thread; OK without one.
Status CheckCancelled(std::string_view stage);

}  // namespace noctua

#endif  // NOCTUA_CORE_UTIL_CANCELLATION_H_
