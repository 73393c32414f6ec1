// Status and StatusOr: the error values that cross every module boundary in Noctua.
//
// Codes mirror the canonical gRPC/absl codes one to one, so the proto/ converters map them
// without a table of special cases. A Status is cheap to copy when OK (no allocation).
// Thread-safety: immutable values; safe to share between threads.
#ifndef NOCTUA_CORE_UTIL_STATUS_H_
#define NOCTUA_CORE_UTIL_STATUS_H_

#include <cstdlib>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>

namespace noctua {

enum class StatusCode : int {
  kOk = 0,
  kCancelled = 1,
  kUnknown = 2,
  kInvalidArgument = 3,
  kDeadlineExceeded = 4,
  kNotFound = 5,
  kAlreadyExists = 6,
  kPermissionDenied = 7,
  kResourceExhausted = 8,
  kFailedPrecondition = 9,
  kAborted = 10,
  kOutOfRange = 11,
  kUnimplemented = 12,
  kInternal = 13,
  kUnavailable = 14,
  kDataLoss = 15,
  kUnauthenticated = 16,
};

// "INVALID_ARGUMENT" and so on, as gRPC spells them.
std::string_view StatusCodeName(StatusCode code);

class [[nodiscard]] Status {
 public:
  Status() = default;  // OK
  Status(StatusCode code, std::string message);

  static Status Ok() { return Status(); }

  bool ok() const { return rep_ == nullptr; }
  StatusCode code() const { return rep_ ? rep_->code : StatusCode::kOk; }
  // Empty for OK.
  const std::string& message() const;

  // "INVALID_ARGUMENT: calibration.fu: must be finite and > 0 (got nan)"; "OK" when ok().
  std::string ToString() const;

  // Returns a copy whose message is "<context>: <message>"; OK stays OK. Used to add the
  // file, field or stage at each boundary an error crosses.
  Status WithContext(std::string_view context) const;

  friend bool operator==(const Status& a, const Status& b) {
    return a.code() == b.code() && a.message() == b.message();
  }
  friend bool operator!=(const Status& a, const Status& b) { return !(a == b); }

 private:
  struct Rep {
    StatusCode code;
    std::string message;
  };
  std::shared_ptr<const Rep> rep_;  // null when OK
};

std::ostream& operator<<(std::ostream& os, const Status& s);

Status CancelledError(std::string message);
Status UnknownError(std::string message);
Status InvalidArgumentError(std::string message);
Status DeadlineExceededError(std::string message);
Status NotFoundError(std::string message);
Status AlreadyExistsError(std::string message);
Status PermissionDeniedError(std::string message);
Status ResourceExhaustedError(std::string message);
Status FailedPreconditionError(std::string message);
Status AbortedError(std::string message);
Status OutOfRangeError(std::string message);
Status UnimplementedError(std::string message);
Status InternalError(std::string message);
Status UnavailableError(std::string message);
Status DataLossError(std::string message);
Status UnauthenticatedError(std::string message);

namespace internal {
[[noreturn]] void DieOnBadStatusAccess(const Status& status);
}  // namespace internal

// StatusOr<T>: a T, or the Status saying why there is none. Accessing the value of an error
// StatusOr aborts the process with the status message (a programming error, not an input
// error: check ok() first).
template <typename T>
class [[nodiscard]] StatusOr {
  static_assert(!std::is_same_v<std::decay_t<T>, Status>, "StatusOr<Status> is not allowed");

 public:
  // An error. Passing an OK status is a programming error and becomes INTERNAL.
  StatusOr(Status status)  // NOLINT(google-explicit-constructor)
      : status_(status.ok() ? InternalError("StatusOr constructed from an OK Status")
                            : std::move(status)) {}
  StatusOr(const T& value) : value_(value) {}       // NOLINT(google-explicit-constructor)
  StatusOr(T&& value) : value_(std::move(value)) {}  // NOLINT(google-explicit-constructor)
  template <typename U, typename = std::enable_if_t<std::is_constructible_v<T, U&&> &&
                                                    !std::is_same_v<std::decay_t<U>, Status> &&
                                                    !std::is_same_v<std::decay_t<U>, T> &&
                                                    !std::is_same_v<std::decay_t<U>, StatusOr>>>
  StatusOr(U&& value) : value_(std::forward<U>(value)) {}  // NOLINT

  bool ok() const { return value_.has_value(); }
  const Status& status() const { return status_; }

  const T& value() const& {
    if (!ok()) internal::DieOnBadStatusAccess(status_);
    return *value_;
  }
  T& value() & {
    if (!ok()) internal::DieOnBadStatusAccess(status_);
    return *value_;
  }
  T&& value() && {
    if (!ok()) internal::DieOnBadStatusAccess(status_);
    return std::move(*value_);
  }
  const T& operator*() const& { return value(); }
  T& operator*() & { return value(); }
  T&& operator*() && { return std::move(*this).value(); }
  const T* operator->() const { return &value(); }
  T* operator->() { return &value(); }

  template <typename U>
  T value_or(U&& fallback) const& {
    return ok() ? *value_ : static_cast<T>(std::forward<U>(fallback));
  }

 private:
  Status status_;  // OK whenever value_ holds a value
  std::optional<T> value_;
};

}  // namespace noctua

#define NOCTUA_STATUS_CONCAT_INNER_(a, b) a##b
#define NOCTUA_STATUS_CONCAT_(a, b) NOCTUA_STATUS_CONCAT_INNER_(a, b)

// Returns from the enclosing function if `expr` (a Status) is not OK.
#define NOCTUA_RETURN_IF_ERROR(expr)                          \
  do {                                                        \
    ::noctua::Status noctua_status_ = (expr);                 \
    if (!noctua_status_.ok()) return noctua_status_;          \
  } while (false)

// NOCTUA_ASSIGN_OR_RETURN(auto x, MakeX()); declares/assigns x from a StatusOr or returns its
// error from the enclosing function.
#define NOCTUA_ASSIGN_OR_RETURN(lhs, expr) \
  NOCTUA_ASSIGN_OR_RETURN_IMPL_(NOCTUA_STATUS_CONCAT_(noctua_statusor_, __LINE__), lhs, expr)
#define NOCTUA_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                  \
  if (!tmp.ok()) return tmp.status();                 \
  lhs = std::move(tmp).value()

#endif  // NOCTUA_CORE_UTIL_STATUS_H_
