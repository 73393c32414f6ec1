#include "core/geometry/frames.h"

#include <array>
#include <cstdio>
#include <cstdlib>

namespace noctua {

CameraMounting CameraMounting::InTheDark() {
  std::array<double, 16> m{};
  for (size_t i = 0; i < 16; ++i) m[i] = kInTheDarkTsvRowMajor[i];
  // The published matrix has six significant digits; accept it at that precision.
  StatusOr<SE3> T = SE3::FromRowMajor(m, 1e-4);
  if (!T.ok()) {
    std::fprintf(stderr, "noctua: built-in T_sv rejected: %s\n", T.status().ToString().c_str());
    std::abort();
  }
  return CameraMounting(*T);
}

}  // namespace noctua
