#include "core/models/block_matching.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "core/data/disparity.h"
#include "core/data/image.h"
#include "core/data/synth/synthesizer.h"
#include "core/geometry/camera_options.h"

namespace noctua {
namespace {

constexpr float kInf = std::numeric_limits<float>::infinity();

// A grey image as plain floats, row-major.
struct Grey {
  int w = 0, h = 0;
  std::vector<float> v;
  Grey(int width, int height) : w(width), h(height), v(static_cast<size_t>(width) * height) {}
  float& at(int x, int y) { return v[static_cast<size_t>(y) * w + x]; }
  float at(int x, int y) const { return v[static_cast<size_t>(y) * w + x]; }
};

at::Tensor ToTensor(const std::vector<const Grey*>& images) {
  const int w = images[0]->w, h = images[0]->h;
  at::Tensor t = at::empty({static_cast<int64_t>(images.size()), 1, h, w}, at::kFloat);
  for (size_t i = 0; i < images.size(); ++i) {
    std::copy(images[i]->v.begin(), images[i]->v.end(), t[i].data_ptr<float>());
  }
  return t;
}

std::vector<float> ToVector(const at::Tensor& t) {
  const at::Tensor c = t.contiguous().to(at::kFloat);
  return std::vector<float>(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
}

// ---------------------------------------------------------------------------------------------
// The reference: the same matcher as block_matching.h describes, in plain loops over pixels,
// disparities and window positions.

Grey ReferencePrefilter(const Grey& g, int cap) {
  Grey out(g.w, g.h);
  auto px = [&](int x, int y) {
    return g.at(std::clamp(x, 0, g.w - 1), std::clamp(y, 0, g.h - 1));
  };
  for (int y = 0; y < g.h; ++y) {
    for (int x = 0; x < g.w; ++x) {
      const float d0 = px(x + 1, y - 1) - px(x - 1, y - 1);
      const float d1 = px(x + 1, y) - px(x - 1, y);
      const float d2 = px(x + 1, y + 1) - px(x - 1, y + 1);
      const float s = std::nearbyint(d0 + d1 * 2 + d2);
      out.at(x, y) = std::clamp(s, static_cast<float>(-cap), static_cast<float>(cap));
    }
  }
  return out;
}

std::vector<float> ReferenceDisparity(const Grey& left, const Grey& right,
                                      const BlockMatchingOptions& o) {
  const int w = left.w, h = left.h, r = o.block_size / 2, k = o.block_size;
  const int lo = o.min_disparity, hi = o.max_disparity(), nd = o.num_disparities;
  const Grey lf = ReferencePrefilter(left, o.pre_filter_cap);
  const Grey rf = ReferencePrefilter(right, o.pre_filter_cap);
  auto col = [&](int x) { return std::clamp(x, 0, w - 1); };
  // cost[(y * w + x) * nd + (d - lo)], +inf where x - d is outside the image.
  std::vector<float> cost(static_cast<size_t>(w) * h * nd, kInf);
  auto at_cost = [&](int x, int y, int d) -> float& {
    return cost[(static_cast<size_t>(y) * w + x) * nd + (d - lo)];
  };
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int d = lo; d <= hi; ++d) {
        if (x - d < 0 || x - d >= w) continue;
        double sum = 0;
        for (int yy = y - r; yy <= y + r; ++yy) {
          if (yy < 0 || yy >= h) continue;
          for (int xx = x - r; xx <= x + r; ++xx) {
            sum += std::fabs(lf.at(col(xx), yy) - rf.at(col(xx - d), yy));
          }
        }
        at_cost(x, y, d) = static_cast<float>(sum);
      }
    }
  }
  // Per pixel before the support check: valid, integer disparity, sub-pixel disparity.
  std::vector<char> valid_pre(static_cast<size_t>(w) * h, 0);
  std::vector<int> integer(valid_pre.size(), 0);
  std::vector<float> estimate(valid_pre.size(), 0);
  for (int y = 0; y < h; ++y) {
    // The right image's winners: over d with x_r + d inside, larger d first on ties.
    std::vector<int> right_best(w, lo);
    for (int xr = 0; xr < w; ++xr) {
      float best = kInf;
      for (int d = hi; d >= lo; --d) {
        const int x = xr + d;
        if (x < 0 || x >= w) continue;
        if (at_cost(x, y, d) < best) {
          best = at_cost(x, y, d);
          right_best[xr] = d;
        }
      }
    }
    for (int x = 0; x < w; ++x) {
      float best = kInf;
      int bd = hi;
      for (int d = hi; d >= lo; --d) {
        if (at_cost(x, y, d) < best) {
          best = at_cost(x, y, d);
          bd = d;
        }
      }
      if (!std::isfinite(best)) continue;
      float offset = 0;
      if (bd > lo && bd < hi) {
        // Equiangular: lines of slopes +-(max(cm, cp) - best) through the three costs.
        const float cm = at_cost(x, y, bd - 1), cp = at_cost(x, y, bd + 1);
        const float slope = std::max(cm, cp) - best;
        if (std::isfinite(cm) && std::isfinite(cp) && slope > 0) {
          offset = (cm - cp) / (slope * 2);
        }
      }
      bool valid = true;
      if (o.uniqueness_ratio > 0) {
        float second = kInf;
        for (int d = lo; d <= hi; ++d) {
          if (std::abs(d - bd) > 1) second = std::min(second, at_cost(x, y, d));
        }
        valid &= second * static_cast<float>(100 - o.uniqueness_ratio) >= best * 100.0f;
      }
      if (o.texture_threshold > 0) {
        double texture = 0;
        for (int yy = y - r; yy <= y + r; ++yy) {
          if (yy < 0 || yy >= h) continue;
          for (int xx = x - r; xx <= x + r; ++xx) texture += std::fabs(lf.at(col(xx), yy));
        }
        valid &= texture >= o.texture_threshold * k * k;
      }
      if (o.lr_max_diff >= 0) valid &= std::abs(right_best[x - bd] - bd) <= o.lr_max_diff;
      const size_t i = static_cast<size_t>(y) * w + x;
      valid_pre[i] = valid;
      integer[i] = bd;
      estimate[i] = static_cast<float>(bd) + offset;
    }
  }
  // Neighbourhood support: the other valid pixels of the window within 1 of this disparity.
  std::vector<float> out(valid_pre.size(), static_cast<float>(o.min_value));
  const int sh = o.support_window / 2;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      if (!valid_pre[i]) continue;
      if (o.support_window > 1 && o.min_support > 0) {
        int support = 0;
        for (int yy = std::max(0, y - sh); yy <= std::min(h - 1, y + sh); ++yy) {
          for (int xx = std::max(0, x - sh); xx <= std::min(w - 1, x + sh); ++xx) {
            const size_t j = static_cast<size_t>(yy) * w + xx;
            support += j != i && valid_pre[j] && std::abs(integer[j] - integer[i]) <= 1;
          }
        }
        const int others = o.support_window * o.support_window - 1;
        if (support < o.min_support * others) continue;
      }
      out[i] = std::max(estimate[i], static_cast<float>(o.min_value));
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Synthetic pairs.

// A random texture with photograph-like local correlation: uniform noise averaged over 3 x 3.
Grey Texture(int w, int h, uint64_t seed, bool integer = true) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 255.0f);
  Grey noise(w + 2, h + 2);
  for (float& v : noise.v) v = u(rng);
  Grey t(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      float s = 0;
      for (int dy = 0; dy < 3; ++dy) {
        for (int dx = 0; dx < 3; ++dx) s += noise.at(x + dx, y + dy);
      }
      t.at(x, y) = integer ? std::round(s / 9) : s / 9;
    }
  }
  return t;
}

// A background plane at disparity d_bg and a foreground rectangle [fx0, fx1) x [fy0, fy1) (left
// image coordinates) at d_fg > d_bg, with sensor noise on the right image. `truth` holds the
// true disparity of every left pixel, `checkable` marks pixels whose whole window sees one
// surface that the right camera also sees.
struct LayeredPair {
  Grey left{0, 0}, right{0, 0};
  std::vector<float> truth;
  std::vector<char> checkable, occluded;
};

LayeredPair MakeLayeredPair(int w, int h, int d_bg, int d_fg, int fx0, int fx1, int fy0, int fy1,
                            int half, double noise, uint64_t seed) {
  const Grey bg = Texture(w + d_bg, h, seed), fg = Texture(w, h, seed + 1);
  LayeredPair p;
  p.left = Grey(w, h);
  p.right = Grey(w, h);
  auto in_fg = [&](int x, int y) { return x >= fx0 && x < fx1 && y >= fy0 && y < fy1; };
  std::mt19937_64 rng(seed + 2);
  std::normal_distribution<double> n(0.0, noise);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      p.left.at(x, y) = in_fg(x, y) ? fg.at(x, y) : bg.at(x, y);
      const float v = in_fg(x + d_fg, y) ? fg.at(x + d_fg, y) : bg.at(x + d_bg, y);
      p.right.at(x, y) = static_cast<float>(std::clamp(std::round(v + n(rng)), 0.0, 255.0));
    }
  }
  auto disparity = [&](int x, int y) { return in_fg(x, y) ? d_fg : d_bg; };
  // Visible in the right image: inside it and, for the background, not behind the foreground.
  auto visible = [&](int x, int y) {
    const int d = disparity(x, y);
    return x - d >= 0 && (d == d_fg || !in_fg(x - d_bg + d_fg, y));
  };
  p.truth.resize(static_cast<size_t>(w) * h);
  p.checkable.assign(p.truth.size(), 0);
  p.occluded.assign(p.truth.size(), 0);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const size_t i = static_cast<size_t>(y) * w + x;
      p.truth[i] = static_cast<float>(disparity(x, y));
      p.occluded[i] = !visible(x, y) && x - disparity(x, y) >= 0;
      bool ok = true;
      for (int yy = y - half; yy <= y + half && ok; ++yy) {
        for (int xx = x - half; xx <= x + half && ok; ++xx) {
          ok = xx >= 0 && xx < w && yy >= 0 && yy < h && disparity(xx, yy) == disparity(x, y) &&
               visible(xx, yy);
        }
      }
      p.checkable[i] = ok;
    }
  }
  return p;
}

struct ShiftScore {
  int checkable = 0, good = 0, valid = 0;
};

ShiftScore Score(const std::vector<float>& d, const std::vector<float>& truth,
                 const std::vector<char>& checkable, float tolerance, float min_value) {
  ShiftScore s;
  for (size_t i = 0; i < d.size(); ++i) {
    if (!checkable[i]) continue;
    ++s.checkable;
    s.valid += d[i] > min_value;
    s.good += d[i] > min_value && std::fabs(d[i] - truth[i]) <= tolerance;
  }
  return s;
}

// ---------------------------------------------------------------------------------------------

struct RefCase {
  const char* name;
  int w, h;
  BlockMatchingOptions options;
  bool integer_images = true;
};

std::vector<RefCase> RefCases() {
  std::vector<RefCase> cases;
  BlockMatchingOptions o;
  o.num_disparities = 16;
  cases.push_back({"default_checks_16", 48, 32, o});
  BlockMatchingOptions small = o;
  small.block_size = 5;
  small.min_disparity = -3;
  small.num_disparities = 12;
  small.uniqueness_ratio = 10;
  small.lr_max_diff = 0;
  small.texture_threshold = 6;
  small.pre_filter_cap = 15;
  small.support_window = 5;
  small.min_support = 0.5;
  cases.push_back({"negative_min_block5", 48, 32, small});
  BlockMatchingOptions bare = o;
  bare.uniqueness_ratio = 0;
  bare.lr_max_diff = -1;
  bare.texture_threshold = 0;
  bare.block_size = 3;
  bare.support_window = 0;
  cases.push_back({"no_checks_block3", 40, 24, bare});
  BlockMatchingOptions offset = o;
  offset.min_disparity = 2;
  offset.num_disparities = 13;
  offset.block_size = 7;
  cases.push_back({"positive_min", 48, 32, offset, /*integer_images=*/false});
  return cases;
}

TEST(BlockMatchingTest, MatchesBruteForceReference) {
  uint64_t seed = 11;
  for (const RefCase& c : RefCases()) {
    SCOPED_TRACE(c.name);
    // Two different pairs in one batch: a layered scene (matches, occlusions) and pure noise
    // on the right (mostly ambiguous).
    LayeredPair p = MakeLayeredPair(c.w, c.h, 3, 9, c.w / 3, c.w / 3 + 14, 6, c.h - 8,
                                    c.options.block_size / 2, 3.0, seed++);
    const Grey other_left = Texture(c.w, c.h, seed++, c.integer_images);
    const Grey other_right = Texture(c.w, c.h, seed++, c.integer_images);
    if (!c.integer_images) {
      const Grey fl = Texture(c.w, c.h, seed++, false);
      for (size_t i = 0; i < p.left.v.size(); ++i) {
        p.left.v[i] = std::clamp(p.left.v[i] + (fl.v[i] - 127.5f) / 50.0f, 0.0f, 255.0f);
      }
    }
    const at::Tensor left = ToTensor({&p.left, &other_left});
    const at::Tensor right = ToTensor({&p.right, &other_right});
    StatusOr<at::Tensor> d = BlockMatchDisparity(left, right, c.options);
    ASSERT_TRUE(d.ok()) << d.status();
    ASSERT_EQ(d->scalar_type(), at::kFloat);
    ASSERT_EQ(d->sizes(), (std::vector<int64_t>{2, c.h, c.w}));
    const float mv = static_cast<float>(c.options.min_value);
    int compared = 0, valid = 0;
    for (int b = 0; b < 2; ++b) {
      const std::vector<float> got = ToVector((*d)[b]);
      const std::vector<float> want = b == 0
                                          ? ReferenceDisparity(p.left, p.right, c.options)
                                          : ReferenceDisparity(other_left, other_right, c.options);
      int mismatches = 0;
      for (size_t i = 0; i < got.size(); ++i) {
        const bool got_valid = got[i] > mv, want_valid = want[i] > mv;
        ++compared;
        valid += want_valid;
        const bool same =
            got_valid == want_valid && (!want_valid || (std::floor(got[i]) == std::floor(want[i]) &&
                                                        std::fabs(got[i] - want[i]) <= 1e-4f));
        if (!same && ++mismatches <= 5) {
          ADD_FAILURE() << "batch " << b << " pixel (" << i % c.w << ", " << i / c.w << "): got "
                        << got[i] << ", reference " << want[i];
        }
        if (!want_valid) {
          EXPECT_EQ(got[i], mv);
        }
      }
      EXPECT_EQ(mismatches, 0) << "batch " << b;
    }
    // Both outcomes occur, so the comparison says something about the checks.
    EXPECT_GT(valid, compared / 5);
    if (c.options.uniqueness_ratio > 0 || c.options.lr_max_diff >= 0) {
      EXPECT_LT(valid, compared * 9 / 10);
    }
  }
}

TEST(BlockMatchingTest, LayoutsAndDtypesAgree) {
  const LayeredPair p = MakeLayeredPair(64, 40, 4, 11, 20, 40, 8, 30, 4, 2.0, 5);
  const at::Tensor l = ToTensor({&p.left}), r = ToTensor({&p.right});
  BlockMatchingOptions o;
  o.num_disparities = 16;
  StatusOr<at::Tensor> a = BlockMatchDisparity(l, r, o);
  StatusOr<at::Tensor> b = BlockMatchDisparity(l.squeeze(1), r.squeeze(1), o);
  StatusOr<at::Tensor> c = BlockMatchDisparity(l.to(at::kDouble), r.to(at::kDouble), o);
  // A transposed (non-contiguous) input holding the same image.
  StatusOr<at::Tensor> e =
      BlockMatchDisparity(l.transpose(2, 3).contiguous().transpose(2, 3), r, o);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok() && e.ok());
  EXPECT_TRUE(at::equal(*a, *b));
  EXPECT_TRUE(at::equal(*a, *c));
  EXPECT_TRUE(at::equal(*a, *e));
  EXPECT_EQ(a->device(), l.device());
}

TEST(BlockMatchingTest, RecoversPiecewiseConstantDisparity) {
  // 160 x 96: background at 6 px, a foreground block at 17 px; noise sigma 2 grey levels.
  const BlockMatchingOptions o;
  const int half = o.block_size / 2;
  const LayeredPair p = MakeLayeredPair(160, 96, 6, 17, 60, 110, 24, 72, half, 2.0, 21);
  StatusOr<at::Tensor> d = BlockMatchDisparity(ToTensor({&p.left}), ToTensor({&p.right}), o);
  ASSERT_TRUE(d.ok()) << d.status();
  const std::vector<float> got = ToVector(*d);
  const ShiftScore s = Score(got, p.truth, p.checkable, 0.25f, 1e-4f);
  std::printf("piecewise: %d checkable, %d valid, %d within 0.25 px\n", s.checkable, s.valid,
              s.good);
  ASSERT_GT(s.checkable, 6000);
  EXPECT_GE(s.good, 0.95 * s.checkable);
  // The left-right check rejects most occluded pixels (no true match exists there).
  int occluded = 0, rejected = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    if (!p.occluded[i]) continue;
    ++occluded;
    rejected += got[i] <= 1e-4f;
  }
  std::printf("piecewise: %d occluded, %d rejected\n", occluded, rejected);
  ASSERT_GT(occluded, 300);
  EXPECT_GT(rejected, 0.6 * occluded);
  // Without the check the same pixels mostly get (wrong) values.
  BlockMatchingOptions no_lr = o;
  no_lr.lr_max_diff = -1;
  no_lr.uniqueness_ratio = 0;
  no_lr.support_window = 0;
  const std::vector<float> loose =
      ToVector(*BlockMatchDisparity(ToTensor({&p.left}), ToTensor({&p.right}), no_lr));
  int loose_rejected = 0;
  for (size_t i = 0; i < got.size(); ++i) loose_rejected += p.occluded[i] && loose[i] <= 1e-4f;
  EXPECT_LT(loose_rejected, 0.3 * occluded);
}

TEST(BlockMatchingTest, RecoversSubPixelShifts) {
  // A camera's view of a smooth surface texture: noise at 4x the pixel resolution, smoothed over
  // 9 x 3 fine samples (about two pixels) and contrast-stretched; each pixel averages 4 fine
  // columns. The right image starts 4 * 9 + q fine columns later: a disparity of 9 + q / 4.
  const int w = 128, h = 64, fine_w = 4 * w + 48;
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<float> u(0.0f, 255.0f);
  Grey noise(fine_w + 8, h + 2);
  for (float& v : noise.v) v = u(rng);
  Grey fine(fine_w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < fine_w; ++x) {
      float s = 0;
      for (int dy = 0; dy < 3; ++dy) {
        for (int dx = 0; dx < 9; ++dx) s += noise.at(x + dx, y + dy);
      }
      fine.at(x, y) = std::clamp(127.5f + 4 * (s / 27 - 127.5f), 0.0f, 255.0f);
    }
  }
  auto pixel = [&](int x0, int y) {
    return std::round(
        (fine.at(x0, y) + fine.at(x0 + 1, y) + fine.at(x0 + 2, y) + fine.at(x0 + 3, y)) / 4);
  };
  BlockMatchingOptions o;
  o.num_disparities = 32;
  const int half = o.block_size / 2;
  for (int q = 0; q < 4; ++q) {
    const float truth = 9 + q / 4.0f;
    Grey left(w, h), right(w, h);
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        left.at(x, y) = pixel(4 * x, y);
        right.at(x, y) = pixel(4 * x + 36 + q, y);
      }
    }
    StatusOr<at::Tensor> d = BlockMatchDisparity(ToTensor({&left}), ToTensor({&right}), o);
    ASSERT_TRUE(d.ok()) << d.status();
    const std::vector<float> got = ToVector(*d);
    std::vector<char> checkable(got.size(), 0);
    for (int y = half; y < h - half; ++y) {
      for (int x = 10 + half + 1; x < w - half; ++x) checkable[static_cast<size_t>(y) * w + x] = 1;
    }
    const ShiftScore s = Score(got, std::vector<float>(got.size(), truth), checkable, 0.25f, 1e-4f);
    double bias = 0;
    for (size_t i = 0; i < got.size(); ++i) {
      if (checkable[i] && got[i] > 1e-4f) bias += (got[i] - truth) / s.valid;
    }
    std::printf("shift %.2f px: %d checkable, %d valid, %d within 0.25 px, mean error %+.3f\n",
                truth, s.checkable, s.valid, s.good, bias);
    EXPECT_GE(s.good, 0.95 * s.checkable) << truth;
    EXPECT_LT(std::fabs(bias), 0.05) << truth;
  }
}

// ---------------------------------------------------------------------------------------------
// A rendered street scene with true depth: the matcher next to StereoSGBM.

at::Tensor GreyTensor(const Image& image) {
  const Image g = ToGrey(image);
  return at::from_blob(const_cast<uint8_t*>(g.data()), {1, 1, g.height(), g.width()}, at::kByte)
      .to(at::kFloat);
}

void Print(const char* what, const DisparityErrorStats& s) {
  std::printf("%-6s density %.3f  mean |e| %.3f  median |e| %.3f  >1px %.3f  >3px %.3f\n", what,
              s.density(), s.mean_abs(), s.median_abs(), s.fraction_over_1px(),
              s.fraction_over_3px());
}

TEST(BlockMatchingTest, RenderedPairAgainstTruthAndSgbm) {
  SynthOptions so;
  so.runs = 1;
  so.frames = 4;
  so.width = 128;
  so.height = 96;
  so.seed = 7;
  so.threads = 2;
  so.route.extension = 80;
  so.world.texture_max_size = 256;
  StatusOr<std::unique_ptr<synth::Synthesizer>> synth =
      synth::Synthesizer::Create(so, CameraOptions());
  ASSERT_TRUE(synth.ok()) << synth.status();
  const StereoCalibration& calib = (*synth)->calibration();
  const synth::RunPlan& run = (*synth)->runs()[0];
  const SgbmOptions sgbm;
  BlockMatchingOptions bm;
  bm.num_disparities = sgbm.num_disparities;
  // The teach run's frames by day (11:00) and the same poses at 01:00, lit by lamps and the
  // headlights only.
  DisparityErrorStats bm_day, sgbm_day, bm_night, sgbm_night;
  for (int frame : {1, 3}) {
    for (bool night : {false, true}) {
      const synth::StereoFrame f = night
                                       ? (*synth)->RenderAt(run.frames[frame].T_world_vehicle, 1.0,
                                                            run.cloudiness, run.seed, frame, 2)
                                       : (*synth)->RenderFrame(0, frame, 2);
      StatusOr<FloatImage> reference = ComputeDisparity(f.left, f.right, sgbm);
      ASSERT_TRUE(reference.ok()) << reference.status();
      StatusOr<at::Tensor> d = BlockMatchDisparity(GreyTensor(f.left), GreyTensor(f.right), bm);
      ASSERT_TRUE(d.ok()) << d.status();
      FloatImage ours(so.width, so.height);
      const std::vector<float> v = ToVector(*d);
      std::copy(v.begin(), v.end(), ours.data());
      StatusOr<DisparityErrorStats> e_bm =
          CompareDisparity(ours, f.depth_left, calib.fu, calib.baseline, sgbm);
      StatusOr<DisparityErrorStats> e_sgbm =
          CompareDisparity(*reference, f.depth_left, calib.fu, calib.baseline, sgbm);
      ASSERT_TRUE(e_bm.ok() && e_sgbm.ok());
      std::printf("frame %d %s (%lld pixels with truth in range)\n", frame, night ? "night" : "day",
                  static_cast<long long>(e_bm->truth_pixels));
      Print("block", *e_bm);
      Print("sgbm", *e_sgbm);
      (night ? bm_night : bm_day).Add(*e_bm);
      (night ? sgbm_night : sgbm_day).Add(*e_sgbm);
    }
  }
  std::printf("day, both frames\n");
  Print("block", bm_day);
  Print("sgbm", sgbm_day);
  std::printf("night, both frames\n");
  Print("block", bm_night);
  Print("sgbm", sgbm_night);
  ASSERT_GT(bm_day.truth_pixels, 5000);
  ASSERT_GT(bm_night.truth_pixels, 5000);
  // By day: a sub-pixel median error, few gross errors, a usable density, and not behind SGBM
  // (whose smoothness terms this local matcher lacks) in any of them by much.
  EXPECT_LT(bm_day.median_abs(), 0.5);
  EXPECT_LT(bm_day.median_abs(), 1.5 * sgbm_day.median_abs());
  EXPECT_LT(bm_day.fraction_over_3px(), 0.02);
  EXPECT_LT(bm_day.mean_abs(), 1.5 * sgbm_day.mean_abs());
  EXPECT_GT(bm_day.density(), 0.5);
  EXPECT_GT(bm_day.density(), 0.8 * sgbm_day.density());
  // By night the local matcher is sparser than SGBM (dark, noisy regions have no reliable
  // local match); what it keeps must still be as accurate.
  EXPECT_LT(bm_night.median_abs(), 0.5);
  EXPECT_LT(bm_night.fraction_over_3px(), std::max(0.02, 2 * sgbm_night.fraction_over_3px()));
  EXPECT_LT(bm_night.mean_abs(), 1.5 * sgbm_night.mean_abs());
  EXPECT_GT(bm_night.density(), 0.2 * sgbm_night.density());
}

// ---------------------------------------------------------------------------------------------

void ExpectInvalid(const StatusOr<at::Tensor>& r, const std::string& needle) {
  ASSERT_FALSE(r.ok()) << "expected an error mentioning '" << needle << "'";
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status();
  EXPECT_NE(r.status().ToString().find(needle), std::string::npos) << r.status();
}

TEST(BlockMatchingTest, BadInputsAreInvalidArguments) {
  const BlockMatchingOptions o;
  const at::Tensor img = at::rand({1, 1, 32, 64}) * 255;
  ExpectInvalid(BlockMatchDisparity(img, at::rand({1, 1, 32, 60}), o),
                "left and right differ in shape: [1, 1, 32, 64] and [1, 1, 32, 60]");
  ExpectInvalid(BlockMatchDisparity(img, img.squeeze(1), o), "differ in shape");
  ExpectInvalid(BlockMatchDisparity(img[0][0], img[0][0], o),
                "left: expected a (B, 1, H, W) or (B, H, W) grey image batch, got [32, 64]");
  ExpectInvalid(BlockMatchDisparity(img, img.expand({1, 3, 32, 64}), o),
                "right: expected a (B, 1, H, W) or (B, H, W) grey image batch, got [1, 3, 32, 64]");
  ExpectInvalid(BlockMatchDisparity(at::Tensor(), img, o), "left: expected");
  ExpectInvalid(BlockMatchDisparity(img.to(at::kByte), img, o),
                "left: expected a floating-point tensor");
  ExpectInvalid(BlockMatchDisparity(img, img.to(at::kInt), o),
                "right: expected a floating-point tensor");
  ExpectInvalid(BlockMatchDisparity(img, at::empty({1, 1, 32, 64}, at::Device(at::kMeta)), o),
                "left is on cpu but right on meta");
  ExpectInvalid(BlockMatchDisparity(at::rand({0, 1, 32, 64}), at::rand({0, 1, 32, 64}), o),
                "empty image batch");
  ExpectInvalid(BlockMatchDisparity(at::rand({1, 32, 47}), at::rand({1, 32, 47}), o),
                "image width 47 must exceed the largest |disparity| searched, 47");
  BlockMatchingOptions negative = o;
  negative.min_disparity = -70;
  ExpectInvalid(BlockMatchDisparity(img, img, negative), "largest |disparity| searched, 70");

  at::Tensor nan = img.clone();
  nan[0][0][5][7] = NAN;
  ExpectInvalid(BlockMatchDisparity(nan, img, o), "left: contains NaN or infinite pixels");
  at::Tensor inf = img.clone();
  inf[0][0][31][63] = INFINITY;
  ExpectInvalid(BlockMatchDisparity(img, inf, o), "right: contains NaN or infinite pixels");
  BlockMatchingOptions unchecked = o;
  unchecked.check_finite = false;
  StatusOr<at::Tensor> u = BlockMatchDisparity(nan, img, unchecked);
  ASSERT_TRUE(u.ok()) << u.status();
  EXPECT_EQ(u->sizes(), (std::vector<int64_t>{1, 32, 64}));

  struct BadOption {
    void (*set)(BlockMatchingOptions*);
    const char* field;
  };
  const BadOption bad[] = {
      {[](BlockMatchingOptions* b) { b->num_disparities = 0; }, "block_matching.num_disparities"},
      {[](BlockMatchingOptions* b) { b->block_size = 4; }, "block_matching.block_size"},
      {[](BlockMatchingOptions* b) { b->block_size = 0; }, "block_matching.block_size"},
      {[](BlockMatchingOptions* b) { b->pre_filter_cap = 0; }, "block_matching.pre_filter_cap"},
      {[](BlockMatchingOptions* b) { b->uniqueness_ratio = 100; },
       "block_matching.uniqueness_ratio"},
      {[](BlockMatchingOptions* b) { b->uniqueness_ratio = NAN; },
       "block_matching.uniqueness_ratio"},
      {[](BlockMatchingOptions* b) { b->texture_threshold = -1; },
       "block_matching.texture_threshold"},
      {[](BlockMatchingOptions* b) { b->min_value = 0; }, "block_matching.min_value"},
      {[](BlockMatchingOptions* b) { b->support_window = 4; }, "block_matching.support_window"},
      {[](BlockMatchingOptions* b) { b->min_support = 1.5; }, "block_matching.min_support"},
      {[](BlockMatchingOptions* b) { b->min_disparity = 1 << 20; }, "block_matching.min_disparity"},
      {[](BlockMatchingOptions* b) {
         b->block_size = 255;
         b->num_disparities = 1024;
       },
       "exceeds the cost keys' range"},
  };
  for (const BadOption& b : bad) {
    BlockMatchingOptions opt = o;
    b.set(&opt);
    EXPECT_EQ(opt.Validate().code(), StatusCode::kInvalidArgument) << b.field;
    ExpectInvalid(BlockMatchDisparity(img, img, opt), b.field);
  }
  EXPECT_TRUE(o.Validate().ok());
}

}  // namespace
}  // namespace noctua
