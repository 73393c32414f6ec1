// Confinement of client-named paths to a directory the operator chose: the coordinator's
// --data-root / --checkpoint-root and the localizer's --model-dir.
// Thread-safety: pure functions (CheckConfinedFile reads the filesystem).
#ifndef NOCTUA_CORE_UTIL_PATHS_H_
#define NOCTUA_CORE_UTIL_PATHS_H_

#include <cstdint>
#include <string>
#include <string_view>

#include "core/util/status.h"

namespace noctua {

// Whether `path` lies inside `root` (both absolute), compared component by component after
// lexical normalisation, so that "/data/../etc" and "/database" are not inside "/data".
bool LexicallyInside(const std::string& path, const std::string& root);

// A file a client may make this process read: `path` must be absolute and lexically inside
// `root` (PERMISSION_DENIED, before the filesystem is touched, so nothing is revealed about
// files elsewhere), still inside `root` once symbolic links are resolved (PERMISSION_DENIED),
// exist (NOT_FOUND), be a regular file (FAILED_PRECONDITION: a FIFO would block the reader, a
// device like /dev/zero never ends) and hold at most `max_bytes` (FAILED_PRECONDITION).
// `field` names the request field in messages.
Status CheckConfinedFile(const std::string& path, const std::string& root, int64_t max_bytes,
                         std::string_view field);

}  // namespace noctua

#endif  // NOCTUA_CORE_UTIL_PATHS_H_
