// A whole rendered world: the scene (route, geometry, materials, lamps), the textures it
// uses and the ground layout along the route (which zone each stretch and side belongs to),
// all drawn from one seed.
// Thread-safety: immutable after Build.
#ifndef NOCTUA_CORE_DATA_SYNTH_WORLD_H_
#define NOCTUA_CORE_DATA_SYNTH_WORLD_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "core/data/synth/scene.h"
#include "core/data/synth/synth_options.h"
#include "core/data/synth/texture_library.h"
#include "core/util/status.h"

namespace noctua::synth {

enum class Zone : uint8_t { kUrban, kSuburban, kPark, kIndustrial, kOpen };
inline constexpr int kNumZones = 5;

// A stretch of the route, s in [s0, s1), with a zone on each side (0: left, 1: right).
struct Stretch {
  double s0 = 0, s1 = 0;
  Zone zone[2] = {Zone::kUrban, Zone::kUrban};
  bool lit = true;   // street lamps along it
  bool kerb = true;  // kerbs and sidewalks (urban and suburban sides)
  int sidewalk_texture[2] = {-1, -1};
  int verge_texture[2] = {-1, -1};  // ground beyond the sidewalk
  Rgb verge_tint[2];
};

// The ground's textures (TextureLibrary ids) and their scales.
struct GroundStyle {
  std::vector<int> asphalt;
  int gravel = -1;
  int grass = -1;
  int soil = -1;
  double asphalt_metres = 2.5;
  double paving_metres = 2.0;
  double verge_metres = 3.0;
};

class World {
 public:
  // Builds the route (long enough for `route_length` metres), the scenery and the lamps.
  static StatusOr<std::unique_ptr<World>> Build(const SynthOptions& options, double route_length);

  const Scene& scene() const { return *scene_; }
  const TextureLibrary& textures() const { return textures_; }
  const GroundStyle& ground() const { return ground_; }
  // The stretch containing arclength s (clamped).
  const Stretch& StretchAt(double s) const;
  const std::vector<Stretch>& stretches() const { return stretches_; }
  const SynthRouteOptions& route_options() const { return route_options_; }
  uint64_t seed() const { return seed_; }

 private:
  World() = default;
  std::unique_ptr<Scene> scene_;
  TextureLibrary textures_;
  GroundStyle ground_;
  std::vector<Stretch> stretches_;
  SynthRouteOptions route_options_;
  uint64_t seed_ = 0;
  friend class WorldBuilder;
};

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_WORLD_H_
