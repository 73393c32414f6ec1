#include "core/util/paths.h"

#include <filesystem>
#include <system_error>

#include <fmt/format.h>

namespace noctua {

bool LexicallyInside(const std::string& path, const std::string& root) {
  namespace fs = std::filesystem;
  const fs::path p = fs::path(path).lexically_normal(), r = fs::path(root).lexically_normal();
  auto pi = p.begin();
  for (auto ri = r.begin(); ri != r.end(); ++ri) {
    if (ri->empty()) continue;  // the trailing "" of "/data/"
    if (pi == p.end() || *pi != *ri) return false;
    ++pi;
  }
  return true;
}

Status CheckConfinedFile(const std::string& path, const std::string& root, int64_t max_bytes,
                         std::string_view field) {
  namespace fs = std::filesystem;
  if (path.empty() || path[0] != '/' || !LexicallyInside(path, root)) {
    return PermissionDeniedError(
        fmt::format("{}: '{}' is not inside {}, the directory this server reads from", field,
                    path, root));
  }
  std::error_code ec;
  const fs::path real = fs::canonical(path, ec);
  if (ec) {
    return NotFoundError(fmt::format("{}: '{}': {}", field, path, ec.message()));
  }
  const fs::path real_root = fs::canonical(root, ec);
  if (ec || !LexicallyInside(real.string(), real_root.string())) {
    return PermissionDeniedError(fmt::format(
        "{}: '{}' resolves to '{}', outside {}", field, path, real.string(), root));
  }
  const fs::file_status st = fs::status(real, ec);
  if (ec || !fs::is_regular_file(st)) {
    return FailedPreconditionError(fmt::format("{}: '{}' is not a regular file", field, path));
  }
  const uintmax_t size = fs::file_size(real, ec);
  if (ec || size > static_cast<uintmax_t>(max_bytes)) {
    return FailedPreconditionError(fmt::format(
        "{}: '{}' holds {} bytes, more than the limit of {}", field, path,
        ec ? std::string("an unknown number of") : std::to_string(size), max_bytes));
  }
  return Status::Ok();
}

}  // namespace noctua
