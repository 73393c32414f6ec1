#include "core/models/block_matching.h"

#include <ATen/ATen.h>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>

#include "core/models/tensor_checks.h"

namespace noctua {
namespace {

// The volume holds int32 keys cost * num_disparities + s (s: the slice of the disparity), so
// that one amin reduction finds both the least cost and its slice. Disallowed disparities get
// keys of at least kNoMatch; every allowed key stays below it.
constexpr int64_t kNoMatch = int64_t{1} << 30;
// Running sums along a row or a column must stay below 2^31.
constexpr int64_t kInt32Limit = (int64_t{1} << 31) - 1;

// Horizontal Sobel of (N, H, W) images with replicated borders: the central difference
// I(x + 1) - I(x - 1) smoothed by [1 2 1] down the columns, rounded to an integer (a no-op for
// 8-bit input), clipped to +-cap and multiplied by `scale`, as int32. Integer costs make every
// later sum exact, so the result does not depend on the device or the order of summation.
at::Tensor Prefilter(const at::Tensor& images, int64_t cap, int64_t scale) {
  const int64_t h = images.size(1), w = images.size(2);
  const at::TensorOptions index = at::TensorOptions().dtype(at::kLong).device(images.device());
  const at::Tensor rows = at::arange(-1, h + 1, index).clamp_(0, h - 1);
  const at::Tensor cols = at::arange(-1, w + 1, index).clamp_(0, w - 1);
  const at::Tensor p = images.index_select(1, rows).index_select(2, cols);  // (N, H + 2, W + 2)
  const at::Tensor dx = p.narrow(2, 2, w) - p.narrow(2, 0, w);              // (N, H + 2, W)
  at::Tensor s = dx.narrow(1, 0, h) + dx.narrow(1, 1, h) * 2 + dx.narrow(1, 2, h);
  return s.round_().clamp_(-cap, cap).to(at::kInt).mul_(scale);
}

// Sums over windows of k consecutive entries along `dim` from a running sum, which overwrites
// `t`: entry j of the result (j < out) is t[j + 1] + ... + t[j + k]. Two kernels whatever k is.
at::Tensor WindowSums(at::Tensor t, int64_t dim, int64_t k, int64_t out) {
  t.cumsum_(dim);
  return t.narrow(dim, k, out) - t.narrow(dim, 0, out);
}

// (B, 1, H, W) or (B, H, W) -> (B, H, W) float32, detached.
at::Tensor AsGreyBatch(const at::Tensor& t) {
  at::Tensor g = t.detach();
  if (g.dim() == 4) g = g.squeeze(1);
  return g.to(at::kFloat);
}

Status CheckInputs(const at::Tensor& left, const at::Tensor& right, const BlockMatchingOptions& o) {
  for (const auto& [t, name] : {std::pair{&left, "left"}, std::pair{&right, "right"}}) {
    const bool grey = t->defined() && (t->dim() == 3 || (t->dim() == 4 && t->size(1) == 1));
    if (!grey) {
      return InvalidArgumentError(
          fmt::format("{}: expected a (B, 1, H, W) or (B, H, W) grey image batch, got {}", name,
                      ShapeString(*t)));
    }
    NOCTUA_RETURN_IF_ERROR(CheckFloating(*t, name));
  }
  if (!left.sizes().equals(right.sizes())) {
    return InvalidArgumentError(fmt::format("left and right differ in shape: {} and {}",
                                            ShapeString(left), ShapeString(right)));
  }
  if (left.device() != right.device()) {
    return InvalidArgumentError(
        fmt::format("left is on {} but right on {}", left.device().str(), right.device().str()));
  }
  const int64_t b = left.size(0), h = left.size(-2), w = left.size(-1);
  if (b < 1 || h < 1 || w < 1) {
    return InvalidArgumentError(
        fmt::format("left and right: empty image batch {}", ShapeString(left)));
  }
  const int64_t reach =
      std::max(std::abs(int64_t{o.min_disparity}), std::abs(int64_t{o.max_disparity()}));
  if (w <= reach) {
    return InvalidArgumentError(fmt::format(
        "image width {} must exceed the largest |disparity| searched, {} (min_disparity {}, "
        "num_disparities {})",
        w, reach, o.min_disparity, o.num_disparities));
  }
  // The running sums (WindowSums) of costs times num_disparities, down the columns and then
  // along the rows of k-row sums, must fit in int32.
  const int64_t k = o.block_size, widest = 2 * int64_t{o.pre_filter_cap} * o.num_disparities;
  const int64_t padded_w =
      w + std::max<int64_t>(0, -o.min_disparity) + std::max<int64_t>(0, o.max_disparity()) + k + 1;
  if (widest * (h + k) > kInt32Limit || widest * k * padded_w > kInt32Limit) {
    return InvalidArgumentError(fmt::format(
        "image {} x {} too large for int32 cost sums with block_size {}, pre_filter_cap {} and "
        "num_disparities {}",
        w, h, o.block_size, o.pre_filter_cap, o.num_disparities));
  }
  return Status::Ok();
}

}  // namespace

Status BlockMatchingOptions::Validate() const {
  if (num_disparities < 1 || num_disparities > 4096) {
    return InvalidArgumentError(fmt::format(
        "block_matching.num_disparities: must be in [1, 4096] (got {})", num_disparities));
  }
  if (std::abs(min_disparity) > 32768) {
    return InvalidArgumentError(fmt::format(
        "block_matching.min_disparity: must be in [-32768, 32768] (got {})", min_disparity));
  }
  if (block_size < 1 || block_size > 255 || block_size % 2 == 0) {
    return InvalidArgumentError(
        fmt::format("block_matching.block_size: must be odd and in [1, 255] (got {})", block_size));
  }
  if (pre_filter_cap < 1 || pre_filter_cap > 63) {
    return InvalidArgumentError(
        fmt::format("block_matching.pre_filter_cap: must be in [1, 63] (got {})", pre_filter_cap));
  }
  const int64_t largest_cost = int64_t{block_size} * block_size * 2 * pre_filter_cap;
  if ((largest_cost + 1) * num_disparities >= kNoMatch) {
    return InvalidArgumentError(fmt::format(
        "block_matching.num_disparities: {} with block_size {} and pre_filter_cap {} exceeds the "
        "cost keys' range (block_size^2 * 2 * pre_filter_cap * num_disparities < 2^30)",
        num_disparities, block_size, pre_filter_cap));
  }
  if (!(uniqueness_ratio >= 0 && uniqueness_ratio < 100)) {
    return InvalidArgumentError(fmt::format(
        "block_matching.uniqueness_ratio: must be in [0, 100) percent (got {})", uniqueness_ratio));
  }
  if (!(texture_threshold >= 0 && std::isfinite(texture_threshold))) {
    return InvalidArgumentError(fmt::format(
        "block_matching.texture_threshold: must be finite and >= 0 (got {})", texture_threshold));
  }
  if (support_window != 0 &&
      (support_window < 3 || support_window > 255 || support_window % 2 == 0)) {
    return InvalidArgumentError(fmt::format(
        "block_matching.support_window: must be 0 (off) or odd and in [3, 255] (got {})",
        support_window));
  }
  if (!(min_support >= 0 && min_support <= 1)) {
    return InvalidArgumentError(
        fmt::format("block_matching.min_support: must be in [0, 1] (got {})", min_support));
  }
  if (!(min_value > 0 && std::isfinite(min_value))) {
    return InvalidArgumentError(
        fmt::format("block_matching.min_value: must be finite and > 0 (got {})", min_value));
  }
  return Status::Ok();
}

StatusOr<at::Tensor> BlockMatchDisparity(const at::Tensor& left, const at::Tensor& right,
                                         const BlockMatchingOptions& o) {
  NOCTUA_RETURN_IF_ERROR(o.Validate());
  NOCTUA_RETURN_IF_ERROR(CheckInputs(left, right, o));
  return CatchTorchErrors("BlockMatchDisparity", [&]() -> StatusOr<at::Tensor> {
    const at::Tensor l = AsGreyBatch(left), r = AsGreyBatch(right);
    if (o.check_finite) {
      // One transfer for both answers.
      const at::Tensor finite = at::stack({at::isfinite(l).all(), at::isfinite(r).all()}).cpu();
      for (int i = 0; i < 2; ++i) {
        if (!finite[i].item<bool>()) {
          return InvalidArgumentError(
              fmt::format("{}: contains NaN or infinite pixels", i == 0 ? "left" : "right"));
        }
      }
    }
    const int64_t batch = l.size(0), h = l.size(1), w = l.size(2);
    const int64_t nd = o.num_disparities, k = o.block_size, half = k / 2;
    const int64_t max_d = o.max_disparity();
    const at::TensorOptions index = at::TensorOptions().dtype(at::kLong).device(l.device());

    // Columns. The left view needs x in [0, W); the right view reads C(x_r + d, d) with x in
    // [min_d, W - 1 + max_d]. So the volume covers x in [-pad_l, W + pad_r) ("out" columns,
    // index x + pad_l) and the costs before the column sums another half + 1 on the left (the
    // running sum's zero) and half on the right.
    const int64_t pad_l = std::max<int64_t>(0, -o.min_disparity);
    const int64_t pad_r = std::max<int64_t>(0, max_d);
    const int64_t w_out = w + pad_l + pad_r;
    const int64_t w_cost = w_out + k;
    // The box sums run down the columns first, on rows of w_alloc >= w_cost columns: an odd
    // count keeps the row stride off multiples of the CPU caches' set spacing (a 512-column
    // row of 50 int32 slices made the CPU scan down the columns 9x slower). The extra column
    // is computed like the others and never read.
    const int64_t w_alloc = w_cost | 1;
    const int64_t x0 = pad_l + half + 1;  // cost column of x = 0
    // Rows: zero rows around the image (half + 1 above, half below) add no cost, which makes
    // the windows at the top and bottom smaller rather than shifted.
    // The prefiltered values are scaled by D: every cost comes out as a multiple of D, leaving
    // the low digits of the keys (below) for the slice index.
    at::Tensor f = Prefilter(at::cat({l, r}, 0), o.pre_filter_cap, nd);
    f = at::constant_pad_nd(f, {0, 0, half + 1, half});  // (2B, H + k, W)

    // Every shifted right image at once: rf[.., j] = R(clamp(j - x0 - max_d)), whose window s
    // of width w_alloc (unfold, a view) is R(x - d) for d = max_d - s. The volume's slices run
    // from the largest disparity (s = 0) down to the smallest.
    const at::Tensor cols_l = (at::arange(w_alloc, index) - x0).clamp_(0, w - 1);
    const at::Tensor cols_r = (at::arange(w_alloc + nd - 1, index) - (x0 + max_d)).clamp_(0, w - 1);
    const at::Tensor lf = f.narrow(0, 0, batch).index_select(2, cols_l);  // (B, H + k, w_alloc)
    const at::Tensor rf = f.narrow(0, batch, batch).index_select(2, cols_r);
    // Written into a contiguous (B, H + k, D, w_alloc) tensor: left to itself, the broadcast
    // would lay the result out with D innermost, and every later pass would be slower.
    const at::TensorOptions vol_options = lf.options();
    at::Tensor vol = at::empty({batch, h + k, nd, w_alloc}, vol_options);
    at::sub_out(vol, lf.unsqueeze(2), rf.unfold(2, w_alloc, 1)).abs_();

    // Box sums over block_size x block_size: down the columns, then along the rows.
    vol = WindowSums(vol, 1, k, h);                   // (B, H, D, w_alloc)
    vol = WindowSums(vol, 3, k, w_out).contiguous();  // (B, H, D, w_out); a no-op copy
    // Keys cost * D + s (the volume already holds cost * D), and kNoMatch + cost * D where the
    // window centre has no match (x - d outside the image) or lies outside the image (columns only
    // the right view reads).
    {
      const at::Tensor xs = at::arange(w_out, index) - pad_l;
      const at::Tensor xr = xs.unsqueeze(0) - (-at::arange(nd, index) + max_d).unsqueeze(1);
      const at::Tensor outside =
          (xs.lt(0) | xs.ge(w)).unsqueeze(0) | xr.lt(0) | xr.ge(w);  // (D, w_out)
      const at::Tensor tag = at::arange(nd, index)
                                 .unsqueeze(1)
                                 .expand({nd, w_out})
                                 .masked_fill(outside, kNoMatch)
                                 .to(at::kInt);
      vol.add_(tag);
    }
    const at::Tensor left_keys = vol.narrow(3, pad_l, w);  // (B, H, D, W): x, d = max_d - s
    // The right image's keys at C(x_r + d, d): element (s, x_r) lies at column
    // x_r + max_d - s + pad_l of slice s, a diagonal: stride w_out - 1 between slices.
    const at::Tensor right_keys =
        vol.as_strided({batch, h, nd, w}, {h * nd * w_out, nd * w_out, w_out - 1, 1},
                       vol.storage_offset() + max_d + pad_l);

    // Winners: the least cost, and among equal costs the first slice, the larger disparity.
    const at::Tensor best_key = left_keys.amin(2);  // (B, H, W)
    const at::Tensor s_best = best_key.remainder(nd);
    const at::Tensor s_right = right_keys.amin(2).remainder(nd);
    at::Tensor valid = best_key.lt(kNoMatch);
    auto cost_of = [&](const at::Tensor& key) {  // +inf where no match
      return at::div(key, nd, "floor").to(at::kFloat).masked_fill_(key.ge(kNoMatch), INFINITY);
    };
    const at::Tensor best = cost_of(best_key);

    // Sub-pixel: the equiangular fit through the costs at d - 1 (slice s + 1), d and d + 1
    // (slice s - 1), two lines of opposite slopes meeting at the minimum. A SAD cost grows
    // linearly away from its minimum, so this fit is unbiased where a parabola would pull the
    // estimates toward integers (a median error of 0.104 px instead of 0.115 on the rendered
    // test pair; 98 % instead of 88 % within 0.25 px of a half-pixel shift).
    const at::Tensor s1 = s_best.unsqueeze(2).to(at::kLong);
    const at::Tensor c_lo = cost_of(left_keys.gather(2, (s1 + 1).clamp_max(nd - 1)).squeeze(2));
    const at::Tensor c_hi = cost_of(left_keys.gather(2, (s1 - 1).clamp_min(0)).squeeze(2));
    const at::Tensor slope = at::maximum(c_lo, c_hi) - best;
    const at::Tensor refine =
        s_best.gt(0) & s_best.lt(nd - 1) & at::isfinite(c_lo) & at::isfinite(c_hi) & slope.gt(0);
    const at::Tensor offset = ((c_lo - c_hi) / (slope * 2)).masked_fill_(refine.logical_not(), 0);
    at::Tensor disparity = (-s_best + max_d).to(at::kFloat) + offset;

    if (o.uniqueness_ratio > 0) {
      // The best of the rest: the slices s - 1, s, s + 1 leave the competition (in place; the
      // right view is already reduced).
      const at::Tensor near = at::cat({s1 - 1, s1, s1 + 1}, 2).clamp_(0, nd - 1);
      at::Tensor rest = left_keys;
      rest.scatter_(2, near, kInt32Limit);
      const at::Tensor second = cost_of(rest.amin(2));
      // OpenCV: invalid when other * (100 - ratio) < best * 100 for any other outside d +- 1.
      valid.logical_and_((second * static_cast<float>(100 - o.uniqueness_ratio)).ge(best * 100.0f));
    }
    vol = at::Tensor();
    if (o.texture_threshold > 0) {
      // In integers: the window sum of |prefiltered| (times D) against the threshold rounded up.
      const at::Tensor texture = WindowSums(WindowSums(lf.abs(), 1, k, h), 2, k, w_out);
      // (Any texture is below kNoMatch: a larger threshold rejects everything.)
      const double least = std::min(std::ceil(o.texture_threshold * k * k) * nd, 1.0 * kNoMatch);
      valid.logical_and_(texture.narrow(2, pad_l, w).ge(static_cast<int64_t>(least)));
    }
    if (o.lr_max_diff >= 0) {
      // The right pixel this one matched, x - d = x - max_d + s, and the slice it picks.
      const at::Tensor xr = (at::arange(w, index) - max_d + s_best).clamp_(0, w - 1);
      const at::Tensor s_back = s_right.gather(2, xr);
      valid.logical_and_((s_back - s_best).abs_().le(o.lr_max_diff));
    }
    if (o.support_window > 1 && o.min_support > 0) {
      // Histograms of the valid neighbours' slices: a one-hot volume (slice s at bin s + 1, so
      // that bins s .. s + 2 exist for every s), zero-padded by half + 1 before and half after
      // in rows and columns (and an odd row length, as above), box-summed like the costs.
      const int64_t sw = o.support_window, sh = sw / 2;
      at::Tensor hist = at::zeros({batch, h + sw, nd + 2, (w + sw) | 1}, vol_options);
      const at::Tensor bin = (s_best + 1).unsqueeze(2).to(at::kLong);  // (B, H, 1, W)
      hist.narrow(1, sh + 1, h)
          .narrow(3, sh + 1, w)
          .scatter_(2, bin, valid.unsqueeze(2).to(at::kInt));
      hist = WindowSums(WindowSums(hist, 1, sw, h), 3, sw, w);  // (B, H, D + 2, W)
      const at::Tensor near = at::cat({bin - 1, bin, bin + 1}, 2);
      const at::Tensor support = hist.gather(2, near).sum(2) - valid.to(at::kInt);  // not itself
      const double least = std::ceil(o.min_support * static_cast<double>(sw * sw - 1));
      valid.logical_and_(support.ge(static_cast<int64_t>(least)));
    }
    const float min_value = static_cast<float>(o.min_value);
    return disparity.clamp_min_(min_value).masked_fill_(valid.logical_not(), min_value);
  });
}

}  // namespace noctua
