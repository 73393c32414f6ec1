#include "core/data/synth/procedural_textures.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/data/synth/random.h"
#include "core/data/synth/texture.h"

namespace noctua::synth {
namespace {

// Value noise on a lattice that wraps every `period` cells: tileable.
double TileNoise(double x, double y, int period, uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int ix = static_cast<int>(fx), iy = static_cast<int>(fy);
  const double tx = SmoothStep01(x - fx), ty = SmoothStep01(y - fy);
  auto h = [&](int a, int b) {
    a = ((a % period) + period) % period;
    b = ((b % period) + period) % period;
    return HashUniform(seed, static_cast<uint64_t>(a), static_cast<uint64_t>(b));
  };
  const double a = h(ix, iy), b = h(ix + 1, iy), c = h(ix, iy + 1), d = h(ix + 1, iy + 1);
  const double top = a + (b - a) * tx, bottom = c + (d - c) * tx;
  return top + (bottom - top) * ty;
}

// Fractal tileable noise over the unit square (u, v in [0, 1)), base frequency `cells`.
double TileFractal(double u, double v, int cells, int octaves, uint64_t seed) {
  double sum = 0, weight = 0, amp = 1;
  int freq = cells;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * TileNoise(u * freq, v * freq, freq, seed + 1013 * static_cast<uint64_t>(o));
    weight += amp;
    amp *= 0.5;
    freq *= 2;
  }
  return sum / weight;
}

struct Canvas {
  int size;
  std::vector<Rgb> px;
  explicit Canvas(int s) : size(s), px(static_cast<size_t>(s) * s) {}
  Rgb& at(int x, int y) { return px[static_cast<size_t>(y) * size + x]; }
  Image ToImage() const {
    Image out(size, size, 3);
    uint8_t* d = out.data();
    for (const Rgb& c : px) {
      *d++ = static_cast<uint8_t>(std::lround(255.0f * LinearToSrgb(c.r)));
      *d++ = static_cast<uint8_t>(std::lround(255.0f * LinearToSrgb(c.g)));
      *d++ = static_cast<uint8_t>(std::lround(255.0f * LinearToSrgb(c.b)));
    }
    return out;
  }
};

Rgb Mix(const Rgb& a, const Rgb& b, double t) {
  const float f = static_cast<float>(std::clamp(t, 0.0, 1.0));
  return a * (1 - f) + b * f;
}

Rgb Jitter(Rng& rng, const Rgb& base, double amount) {
  return Rgb(static_cast<float>(base.r * (1 + amount * (rng.Uniform() * 2 - 1))),
             static_cast<float>(base.g * (1 + amount * (rng.Uniform() * 2 - 1))),
             static_cast<float>(base.b * (1 + amount * (rng.Uniform() * 2 - 1))));
}

void Asphalt(Canvas& c, uint64_t seed, Rng& rng) {
  const float base = static_cast<float>(rng.Uniform(0.05, 0.09));
  const Rgb tone(base, base * 1.01f, base * 1.04f);
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size, v = static_cast<double>(y) / c.size;
      const double stain = TileFractal(u, v, 4, 4, seed);
      const double grain = HashUniform(seed, 77, x, y);
      double shade = 0.75 + 0.5 * stain + 0.45 * (grain - 0.5);
      if (HashUniform(seed, 91, x, y) < 0.035) shade *= 1.9;  // bright aggregate
      c.at(x, y) = tone * static_cast<float>(shade);
    }
  }
}

void Paving(Canvas& c, uint64_t seed, Rng& rng) {
  const int slabs = rng.UniformInt(3, 5);
  const Rgb tone = Jitter(rng, Rgb(0.30f, 0.29f, 0.27f), 0.15);
  const double joint = 0.035;
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size * slabs;
      const double v = static_cast<double>(y) / c.size * slabs;
      const int su = static_cast<int>(u), sv = static_cast<int>(v);
      const double fu = u - su, fv = v - sv;
      const double slab = HashUniform(seed, 5, su, sv);
      const double n =
          TileFractal(static_cast<double>(x) / c.size, static_cast<double>(y) / c.size, 8, 3, seed);
      double shade = 0.8 + 0.3 * slab + 0.3 * (n - 0.5) + 0.15 * (HashUniform(seed, 6, x, y) - 0.5);
      if (fu < joint || fv < joint) shade *= 0.45;
      c.at(x, y) = tone * static_cast<float>(shade);
    }
  }
}

void Plaster(Canvas& c, uint64_t seed, Rng& rng) {
  const Rgb tone = Jitter(rng, Rgb(0.55f, 0.52f, 0.47f), 0.2);
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size, v = static_cast<double>(y) / c.size;
      const double n = TileFractal(u, v, 4, 5, seed);
      const double streak = TileNoise(u * 16, v * 2, 16, seed + 3);  // rain streaks
      const double shade =
          0.7 + 0.45 * n - 0.15 * streak + 0.08 * (HashUniform(seed, 9, x, y) - 0.5);
      c.at(x, y) = tone * static_cast<float>(shade);
    }
  }
}

void Brick(Canvas& c, uint64_t seed, Rng& rng) {
  const int rows = 8 * rng.UniformInt(1, 2);
  const int per_row = rows / 2;
  const Rgb brick = Jitter(rng, Rgb(0.32f, 0.12f, 0.07f), 0.3);
  const Rgb mortar = Jitter(rng, Rgb(0.35f, 0.33f, 0.30f), 0.2);
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double v = static_cast<double>(y) / c.size * rows;
      const int row = static_cast<int>(v);
      const double u = static_cast<double>(x) / c.size * per_row + (row % 2) * 0.5;
      const int col = static_cast<int>(std::floor(u));
      const double fu = u - col, fv = v - row;
      const double wcol = ((col % per_row) + per_row) % per_row;
      const double b = HashUniform(seed, 11, static_cast<uint64_t>(wcol), row);
      const double n = HashUniform(seed, 12, x, y);
      Rgb colour = brick * static_cast<float>(0.6 + 0.8 * b + 0.25 * (n - 0.5));
      if (fu < 0.05 || fv < 0.09) colour = mortar * static_cast<float>(0.85 + 0.3 * n);
      c.at(x, y) = colour;
    }
  }
}

void Planks(Canvas& c, uint64_t seed, Rng& rng) {
  const int planks = rng.UniformInt(6, 12);
  const Rgb wood = Jitter(rng, Rgb(0.30f, 0.18f, 0.09f), 0.3);
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size;
      const double v = static_cast<double>(y) / c.size * planks;
      const int p = static_cast<int>(v);
      const double grain = TileNoise(u * 64, v * 3 + p * 17, 64, seed + 1);
      const double tone = HashUniform(seed, 21, p);
      double shade = 0.6 + 0.5 * tone + 0.35 * grain;
      if (v - p < 0.06) shade *= 0.35;
      c.at(x, y) = wood * static_cast<float>(shade);
    }
  }
}

void Bark(Canvas& c, uint64_t seed, Rng& rng) {
  const Rgb tone = Jitter(rng, Rgb(0.13f, 0.09f, 0.06f), 0.25);
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size, v = static_cast<double>(y) / c.size;
      const double ridges = TileFractal(u * 1.0, v * 0.125, 32, 3, seed);  // vertical streaks
      const double n = TileFractal(u, v, 8, 4, seed + 5);
      const double shade = 0.4 + 1.1 * ridges * ridges + 0.3 * n;
      c.at(x, y) = tone * static_cast<float>(shade);
    }
  }
}

void Foliage(Canvas& c, uint64_t seed, Rng& rng) {
  const Rgb dark = Jitter(rng, Rgb(0.02f, 0.05f, 0.015f), 0.3);
  const Rgb light = Jitter(rng, Rgb(0.10f, 0.20f, 0.04f), 0.35);
  for (auto& p : c.px) p = dark;
  // Overlapping leaves: small ellipses of varied green, drawn with wrap-around.
  const int leaves = c.size * c.size / 18;
  for (int i = 0; i < leaves; ++i) {
    const double cx = rng.Uniform() * c.size, cy = rng.Uniform() * c.size;
    const double r = rng.Uniform(1.5, 4.5);
    const double angle = rng.Uniform(0, 3.14159);
    const double ca = std::cos(angle), sa = std::sin(angle);
    const Rgb colour = Mix(dark, light, rng.Uniform(0.2, 1.0));
    const int ri = static_cast<int>(std::ceil(r * 1.6));
    for (int dy = -ri; dy <= ri; ++dy) {
      for (int dx = -ri; dx <= ri; ++dx) {
        const double a = (dx * ca + dy * sa) / r, b = (-dx * sa + dy * ca) / (0.55 * r);
        const double q = a * a + b * b;
        if (q > 1) continue;
        const int x = ((static_cast<int>(cx) + dx) % c.size + c.size) % c.size;
        const int y = ((static_cast<int>(cy) + dy) % c.size + c.size) % c.size;
        c.at(x, y) = colour * static_cast<float>(1.0 - 0.35 * q);
      }
    }
  }
}

void MetalRibs(Canvas& c, uint64_t seed, Rng& rng) {
  const Rgb paint = Jitter(rng, Rgb(0.15f, 0.22f, 0.30f), 0.6);
  const Rgb rust(0.20f, 0.08f, 0.03f);
  const int ribs = 16 * rng.UniformInt(1, 2);
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size, v = static_cast<double>(y) / c.size;
      const double rib = 0.5 + 0.5 * std::cos(u * ribs * 6.283185307);
      const double r = TileFractal(u, v, 4, 5, seed);
      Rgb colour = paint * static_cast<float>(0.65 + 0.5 * rib);
      colour = Mix(colour, rust * static_cast<float>(0.7 + rib * 0.5), (r - 0.55) * 4);
      c.at(x, y) = colour;
    }
  }
}

void Cobbles(Canvas& c, uint64_t seed, Rng& rng) {
  const int cells = rng.UniformInt(6, 10);
  const Rgb tone = Jitter(rng, Rgb(0.22f, 0.21f, 0.20f), 0.2);
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size * cells;
      const double v = static_cast<double>(y) / c.size * cells;
      const int cu = static_cast<int>(u), cv = static_cast<int>(v);
      double best = 1e9, second = 1e9;
      uint64_t best_id = 0;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int gx = cu + dx, gy = cv + dy;
          const int wx = ((gx % cells) + cells) % cells, wy = ((gy % cells) + cells) % cells;
          const double px = gx + 0.15 + 0.7 * HashUniform(seed, 31, wx, wy);
          const double py = gy + 0.15 + 0.7 * HashUniform(seed, 32, wx, wy);
          const double d = std::hypot(u - px, v - py);
          if (d < best) {
            second = best;
            best = d;
            best_id = static_cast<uint64_t>(wy * cells + wx);
          } else if (d < second) {
            second = d;
          }
        }
      }
      const double edge = second - best;
      double shade = 0.7 + 0.6 * HashUniform(seed, 33, best_id) - 0.3 * best;
      if (edge < 0.08) shade *= 0.35;
      c.at(x, y) = tone * static_cast<float>(shade);
    }
  }
}

void Soil(Canvas& c, uint64_t seed, Rng& rng) {
  const Rgb tone = Jitter(rng, Rgb(0.13f, 0.09f, 0.055f), 0.25);
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size, v = static_cast<double>(y) / c.size;
      const double n = TileFractal(u, v, 4, 6, seed);
      const double g = HashUniform(seed, 41, x, y);
      const double shade = 0.5 + 0.9 * n + 0.3 * (g - 0.5);
      c.at(x, y) = tone * static_cast<float>(shade);
    }
  }
}

void Paint(Canvas& c, uint64_t seed, Rng& rng) {
  for (int y = 0; y < c.size; ++y) {
    for (int x = 0; x < c.size; ++x) {
      const double u = static_cast<double>(x) / c.size, v = static_cast<double>(y) / c.size;
      const double n = TileFractal(u, v, 2, 4, seed);
      const float shade = static_cast<float>(0.85 + 0.25 * n);
      c.at(x, y) = Rgb(0.6f, 0.6f, 0.6f) * shade;  // tinted per object
    }
  }
}

void Poster(Canvas& c, uint64_t seed, Rng& rng) {
  auto colour = [&rng] {
    return Rgb(static_cast<float>(std::pow(rng.Uniform(), 1.5)),
               static_cast<float>(std::pow(rng.Uniform(), 1.5)),
               static_cast<float>(std::pow(rng.Uniform(), 1.5))) *
           0.8f;
  };
  const Rgb background = colour();
  for (auto& p : c.px) p = background;
  // Stripes, discs, boxes and "text" rows of small blocks.
  const int shapes = rng.UniformInt(6, 16);
  for (int s = 0; s < shapes; ++s) {
    const Rgb col = colour();
    const int type = rng.UniformInt(0, 3);
    const double cx = rng.Uniform() * c.size, cy = rng.Uniform() * c.size;
    const double w = rng.Uniform(0.05, 0.5) * c.size, h = rng.Uniform(0.05, 0.5) * c.size;
    for (int y = 0; y < c.size; ++y) {
      for (int x = 0; x < c.size; ++x) {
        const double dx = x - cx, dy = y - cy;
        bool inside = false;
        if (type == 0) inside = std::abs(dx) < w / 2 && std::abs(dy) < h / 2;
        if (type == 1) inside = dx * dx + dy * dy < w * w / 4;
        if (type == 2) inside = std::abs(dy) < h / 8;
        if (type == 3) {
          inside = std::abs(dy) < c.size / 40.0 && std::abs(dx) < w &&
                   HashUniform(seed, 51, s, static_cast<uint64_t>((x + 10000) / 6)) < 0.7 &&
                   ((x / 3) % 2 == 0);
        }
        if (inside) c.at(x, y) = col;
      }
    }
  }
}

}  // namespace

std::string_view ProceduralKindName(ProceduralKind kind) {
  switch (kind) {
    case ProceduralKind::kAsphalt:
      return "asphalt";
    case ProceduralKind::kPaving:
      return "paving";
    case ProceduralKind::kPlaster:
      return "plaster";
    case ProceduralKind::kBrick:
      return "brick";
    case ProceduralKind::kPlanks:
      return "planks";
    case ProceduralKind::kBark:
      return "bark";
    case ProceduralKind::kFoliage:
      return "foliage";
    case ProceduralKind::kMetalRibs:
      return "metal_ribs";
    case ProceduralKind::kCobbles:
      return "cobbles";
    case ProceduralKind::kSoil:
      return "soil";
    case ProceduralKind::kPaint:
      return "paint";
    case ProceduralKind::kPoster:
      return "poster";
  }
  return "unknown";
}

Image MakeProceduralTexture(ProceduralKind kind, int size, uint64_t seed) {
  Canvas c(size);
  Rng rng(seed);
  switch (kind) {
    case ProceduralKind::kAsphalt:
      Asphalt(c, seed, rng);
      break;
    case ProceduralKind::kPaving:
      Paving(c, seed, rng);
      break;
    case ProceduralKind::kPlaster:
      Plaster(c, seed, rng);
      break;
    case ProceduralKind::kBrick:
      Brick(c, seed, rng);
      break;
    case ProceduralKind::kPlanks:
      Planks(c, seed, rng);
      break;
    case ProceduralKind::kBark:
      Bark(c, seed, rng);
      break;
    case ProceduralKind::kFoliage:
      Foliage(c, seed, rng);
      break;
    case ProceduralKind::kMetalRibs:
      MetalRibs(c, seed, rng);
      break;
    case ProceduralKind::kCobbles:
      Cobbles(c, seed, rng);
      break;
    case ProceduralKind::kSoil:
      Soil(c, seed, rng);
      break;
    case ProceduralKind::kPaint:
      Paint(c, seed, rng);
      break;
    case ProceduralKind::kPoster:
      Poster(c, seed, rng);
      break;
  }
  return c.ToImage();
}

}  // namespace noctua::synth
