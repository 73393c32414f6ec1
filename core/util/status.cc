#include "core/util/status.h"

#include <cstdio>

namespace noctua {

std::string_view StatusCodeName(StatusCode code) {
  switch (code) {
    case StatusCode::kOk: return "OK";
    case StatusCode::kCancelled: return "CANCELLED";
    case StatusCode::kUnknown: return "UNKNOWN";
    case StatusCode::kInvalidArgument: return "INVALID_ARGUMENT";
    case StatusCode::kDeadlineExceeded: return "DEADLINE_EXCEEDED";
    case StatusCode::kNotFound: return "NOT_FOUND";
    case StatusCode::kAlreadyExists: return "ALREADY_EXISTS";
    case StatusCode::kPermissionDenied: return "PERMISSION_DENIED";
    case StatusCode::kResourceExhausted: return "RESOURCE_EXHAUSTED";
    case StatusCode::kFailedPrecondition: return "FAILED_PRECONDITION";
    case StatusCode::kAborted: return "ABORTED";
    case StatusCode::kOutOfRange: return "OUT_OF_RANGE";
    case StatusCode::kUnimplemented: return "UNIMPLEMENTED";
    case StatusCode::kInternal: return "INTERNAL";
    case StatusCode::kUnavailable: return "UNAVAILABLE";
    case StatusCode::kDataLoss: return "DATA_LOSS";
    case StatusCode::kUnauthenticated: return "UNAUTHENTICATED";
  }
  return "UNKNOWN_CODE";
}

Status::Status(StatusCode code, std::string message) {
  if (code != StatusCode::kOk) rep_ = std::make_shared<const Rep>(Rep{code, std::move(message)});
}

const std::string& Status::message() const {
  static const std::string* const kEmpty = new std::string();
  return rep_ ? rep_->message : *kEmpty;
}

std::string Status::ToString() const {
  if (ok()) return "OK";
  std::string out(StatusCodeName(code()));
  if (!rep_->message.empty()) {
    out += ": ";
    out += rep_->message;
  }
  return out;
}

Status Status::WithContext(std::string_view context) const {
  if (ok() || context.empty()) return *this;
  std::string msg(context);
  msg += ": ";
  msg += message();
  return Status(code(), std::move(msg));
}

std::ostream& operator<<(std::ostream& os, const Status& s) { return os << s.ToString(); }

#define NOCTUA_DEFINE_ERROR_(Name, Code) \
  Status Name(std::string message) { return Status(StatusCode::Code, std::move(message)); }
NOCTUA_DEFINE_ERROR_(CancelledError, kCancelled)
NOCTUA_DEFINE_ERROR_(UnknownError, kUnknown)
NOCTUA_DEFINE_ERROR_(InvalidArgumentError, kInvalidArgument)
NOCTUA_DEFINE_ERROR_(DeadlineExceededError, kDeadlineExceeded)
NOCTUA_DEFINE_ERROR_(NotFoundError, kNotFound)
NOCTUA_DEFINE_ERROR_(AlreadyExistsError, kAlreadyExists)
NOCTUA_DEFINE_ERROR_(PermissionDeniedError, kPermissionDenied)
NOCTUA_DEFINE_ERROR_(ResourceExhaustedError, kResourceExhausted)
NOCTUA_DEFINE_ERROR_(FailedPreconditionError, kFailedPrecondition)
NOCTUA_DEFINE_ERROR_(AbortedError, kAborted)
NOCTUA_DEFINE_ERROR_(OutOfRangeError, kOutOfRange)
NOCTUA_DEFINE_ERROR_(UnimplementedError, kUnimplemented)
NOCTUA_DEFINE_ERROR_(InternalError, kInternal)
NOCTUA_DEFINE_ERROR_(UnavailableError, kUnavailable)
NOCTUA_DEFINE_ERROR_(DataLossError, kDataLoss)
NOCTUA_DEFINE_ERROR_(UnauthenticatedError, kUnauthenticated)
#undef NOCTUA_DEFINE_ERROR_

namespace internal {
void DieOnBadStatusAccess(const Status& status) {
  std::fprintf(stderr, "noctua: value() of a StatusOr holding an error: %s\n",
               status.ToString().c_str());
  std::abort();
}
}  // namespace internal

}  // namespace noctua
