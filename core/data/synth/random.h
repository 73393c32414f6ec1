// Deterministic randomness for the renderer: the same seed gives the same world, paths and
// noise on every platform and for any number of threads.
//
// - Rng: a sequential generator (SplitMix64) with its own uniform and normal draws (the
//   std:: distributions differ between standard libraries).
// - Hash-based draws (HashU64, HashUniform, HashNormal) for per-pixel noise: the value depends
//   only on the keys, never on the order in which threads render.
// - ValueNoise2/3: smooth lattice noise in [0, 1] for procedural textures and stains.
// Thread-safety: Rng is a value type (one per thread); the free functions are pure.
#ifndef NOCTUA_CORE_DATA_SYNTH_RANDOM_H_
#define NOCTUA_CORE_DATA_SYNTH_RANDOM_H_

#include <cmath>
#include <cstdint>

namespace noctua::synth {

inline uint64_t SplitMix64(uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// A hash of up to four keys.
inline uint64_t HashU64(uint64_t a, uint64_t b = 0, uint64_t c = 0, uint64_t d = 0) {
  uint64_t h = SplitMix64(a ^ 0x51ed270b27a1c3d5ULL);
  h = SplitMix64(h ^ b);
  h = SplitMix64(h ^ c);
  return SplitMix64(h ^ d);
}

// Uniform in [0, 1) from 53 random bits.
inline double BitsToUnit(uint64_t bits) { return static_cast<double>(bits >> 11) * 0x1.0p-53; }

inline double HashUniform(uint64_t a, uint64_t b = 0, uint64_t c = 0, uint64_t d = 0) {
  return BitsToUnit(HashU64(a, b, c, d));
}

// Standard normal (Box-Muller on two hashed uniforms).
inline double HashNormal(uint64_t a, uint64_t b = 0, uint64_t c = 0, uint64_t d = 0) {
  const uint64_t h = HashU64(a, b, c, d);
  const double u1 = (static_cast<double>(h >> 40) + 0.5) * 0x1.0p-24;
  const double u2 = static_cast<double>(h & 0xffffff) * 0x1.0p-24;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
}

class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(SplitMix64(seed ^ 0x2545f4914f6cdd1dULL)) {}
  uint64_t NextU64() {
    state_ += 0x9e3779b97f4a7c15ULL;
    uint64_t z = state_;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
  }
  double Uniform() { return BitsToUnit(NextU64()); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Integer in [lo, hi].
  int UniformInt(int lo, int hi) {
    return lo + static_cast<int>(Uniform() * (static_cast<double>(hi) - lo + 1));
  }
  bool Bernoulli(double p) { return Uniform() < p; }
  double Normal() {
    const double u1 = 1.0 - Uniform();
    const double u2 = Uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  // A child generator for an independent stream (e.g. one per run).
  Rng Fork(uint64_t key) { return Rng(HashU64(NextU64(), key)); }

 private:
  uint64_t state_;
};

inline double SmoothStep01(double t) { return t * t * (3.0 - 2.0 * t); }

// Lattice value noise with smooth interpolation, in [0, 1].
inline double ValueNoise2(double x, double y, uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  const double tx = SmoothStep01(x - fx), ty = SmoothStep01(y - fy);
  auto h = [seed](int64_t a, int64_t b) {
    return HashUniform(seed, static_cast<uint64_t>(a), static_cast<uint64_t>(b));
  };
  const double a = h(ix, iy), b = h(ix + 1, iy), c = h(ix, iy + 1), d = h(ix + 1, iy + 1);
  return (a + (b - a) * tx) + ((c + (d - c) * tx) - (a + (b - a) * tx)) * ty;
}

// Sum of `octaves` value noises, each twice the frequency and half the weight, in [0, 1].
inline double FractalNoise2(double x, double y, uint64_t seed, int octaves) {
  double sum = 0, weight = 0, amp = 1, freq = 1;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * ValueNoise2(x * freq, y * freq, seed + static_cast<uint64_t>(o) * 7919);
    weight += amp;
    amp *= 0.5;
    freq *= 2.0;
  }
  return sum / weight;
}

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_RANDOM_H_
