#include "core/features/surf_filters.h"

#include <fmt/format.h>

namespace noctua {

StatusOr<HessianFilter> MakeHessianFilter(int size) {
  if (size <= 0) return InvalidArgumentError(fmt::format("SURF filter size {} <= 0", size));
  int m = 1;
  while (size % (2 * m) == 0) m *= 2;  // the power-of-two factor
  const int base = size / m;
  if (base < 9 || (base - 9) % 6 != 0) {
    return InvalidArgumentError(fmt::format("SURF filter size {} is not 2^o (9 + 6 k)", size));
  }
  const int l0 = base / 3;
  HessianFilter f;
  f.size = size;
  // Base-grid boxes, then scaled by m with the weight over the scaled area.
  auto add = [m](std::vector<SurfBox>* boxes, int x0, int y0, int x1, int y1, double w) {
    const double area = static_cast<double>(m) * m * (x1 - x0) * (y1 - y0);
    boxes->push_back({m * x0, m * y0, m * x1, m * y1, w / area});
  };
  const int top = (l0 + 1) / 2;  // first row of the Dxx lobes (2 l0 - 1 rows, centred)
  const int tall = 2 * l0 - 1;
  const double lobe_w[3] = {1.0, -2.0, 1.0};
  for (int k = 0; k < 3; ++k) {
    add(&f.dxx, k * l0, top, (k + 1) * l0, top + tall, lobe_w[k]);
    add(&f.dyy, top, k * l0, top + tall, (k + 1) * l0, lobe_w[k]);
  }
  const int c = (base - 1) / 2;  // centre row and column: the gap of Dxy
  add(&f.dxy, c - l0, c - l0, c, c, 1.0);
  add(&f.dxy, c + 1, c - l0, c + 1 + l0, c, -1.0);
  add(&f.dxy, c - l0, c + 1, c, c + 1 + l0, -1.0);
  add(&f.dxy, c + 1, c + 1, c + 1 + l0, c + 1 + l0, 1.0);
  return f;
}

}  // namespace noctua
