// noctua::Status <-> grpc::Status. The codes are numerically identical by design
// (core/util/status.h), so the mapping is lossless in both directions.
#ifndef NOCTUA_PROTO_CONVERT_STATUS_CONVERT_H_
#define NOCTUA_PROTO_CONVERT_STATUS_CONVERT_H_

#include <grpcpp/support/status.h>

#include "core/util/status.h"

namespace noctua {

grpc::Status ToGrpcStatus(const Status& status);
Status FromGrpcStatus(const grpc::Status& status);

}  // namespace noctua

#endif  // NOCTUA_PROTO_CONVERT_STATUS_CONVERT_H_
