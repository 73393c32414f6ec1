// Procedural textures: asphalt, paving, plaster, bricks, planks, bark, foliage, corrugated
// metal, cobbles, soil, car paint and poster graphics, each drawn from a seed so that every
// variant differs. Output is 8-bit sRGB, tileable (repeat wrap) unless said otherwise.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_DATA_SYNTH_PROCEDURAL_TEXTURES_H_
#define NOCTUA_CORE_DATA_SYNTH_PROCEDURAL_TEXTURES_H_

#include <cstdint>
#include <string_view>

#include "core/data/image.h"

namespace noctua::synth {

enum class ProceduralKind {
  kAsphalt,
  kPaving,
  kPlaster,
  kBrick,
  kPlanks,
  kBark,
  kFoliage,
  kMetalRibs,
  kCobbles,
  kSoil,
  kPaint,
  kPoster,  // random shapes and stripes: signs, shop fronts, posters (not tileable)
};
std::string_view ProceduralKindName(ProceduralKind kind);

// A size x size texture of `kind` (size a power of two for tileable lattice noise).
Image MakeProceduralTexture(ProceduralKind kind, int size, uint64_t seed);

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_PROCEDURAL_TEXTURES_H_
