// Small file helpers shared by every module that reads or writes files.
// Thread-safety: the functions are reentrant; concurrent writers of one path race at the
// final rename (the last one wins, and readers never see a partial file).
#ifndef NOCTUA_CORE_UTIL_FILES_H_
#define NOCTUA_CORE_UTIL_FILES_H_

#include <string>
#include <string_view>

#include "core/util/status.h"

namespace noctua {

// Whole file as bytes. NOT_FOUND when it does not exist; the message names the path.
StatusOr<std::string> ReadFileToString(const std::string& path);

// Writes `data` to `path` so that readers see either the old file or the whole new one:
// a temporary file beside it, fsync, rename over the target, fsync of the directory.
Status WriteFileAtomic(const std::string& path, std::string_view data);

// mkdir -p. OK if it exists already as a directory.
Status MakeDirectories(const std::string& path);

bool PathExists(const std::string& path);

}  // namespace noctua

#endif  // NOCTUA_CORE_UTIL_FILES_H_
