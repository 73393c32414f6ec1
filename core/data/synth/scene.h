// The geometry and materials of a rendered world: the ground plane z = 0 (its look comes from
// the route's ground map), yaw-rotated boxes, vertical cylinders and axis-aligned ellipsoids,
// street lamps as point lights, all in the world frame (x east, y north, z up, metres).
// Intersections are exact (closed form per primitive, a BVH over them).
// Thread-safety: immutable after Finalize; Intersect and Occluded may run on any thread.
#ifndef NOCTUA_CORE_DATA_SYNTH_SCENE_H_
#define NOCTUA_CORE_DATA_SYNTH_SCENE_H_

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "core/data/synth/bvh.h"
#include "core/data/synth/route.h"
#include "core/data/synth/texture.h"

namespace noctua::synth {

// Lit windows: a grid of panes over a facade (face coordinates in metres).
struct WindowGrid {
  double spacing_u = 3.0;  // column pitch
  double spacing_v = 3.2;  // floor height
  double width = 1.3;
  double height = 1.6;
  double first_sill = 1.0;  // height of the lowest sill above the box bottom
  Rgb frame_colour{0.05f, 0.05f, 0.05f};
};

struct Material {
  int texture = -1;       // TextureLibrary id; -1: flat tint
  Rgb tint{1, 1, 1};      // multiplies the texture (linear)
  double metres_u = 1.0;  // metres per texture repeat, along the face
  double metres_v = 1.0;  // metres per texture repeat, up the face
  double offset_u = 0, offset_v = 0;
  float gloss = 0.0f;    // strength of a Blinn-Phong highlight (0: matte)
  bool windows = false;  // facade with a WindowGrid
  WindowGrid grid;
  bool lamp_head = false;           // glows while the street lamps burn
  bool headlamp_reflector = false;  // retro-reflective (signs, number plates)
};

enum class PrimitiveType : uint8_t { kBox, kCylinder, kEllipsoid };

struct Primitive {
  PrimitiveType type = PrimitiveType::kBox;
  int material = 0;      // sides
  int top_material = 0;  // box top and bottom, cylinder caps
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  // Box: half extents along its local x, y, z (local x = (cos yaw, sin yaw, 0)).
  // Cylinder: half.x() radius, half.z() half height. Ellipsoid: radii.
  Eigen::Vector3d half = Eigen::Vector3d::Ones();
  double yaw = 0;
  double cos_yaw = 1, sin_yaw = 0;  // filled by Scene::Add
  uint32_t id = 0;                  // stable identity (window lighting draws from it)
  Aabb Bounds() const;
};

// A street lamp: a point light hanging at `position`, radiating mostly downwards.
struct StreetLamp {
  Eigen::Vector3d position;
  uint32_t id = 0;
};

// What a ray hit.
struct Hit {
  double t = 0;                   // ray parameter (units of |dir|)
  Eigen::Vector3d point;          // world
  Eigen::Vector3d normal;         // unit, facing the ray's origin side
  int material = -1;              // -1: the ground
  int primitive = -1;             // -1: the ground
  double face_u = 0, face_v = 0;  // metres across and up the face hit (texture and windows)
  int face = 0;                   // which face of a box (0..5), 6 cylinder side, 7 cap
};

class Scene {
 public:
  explicit Scene(Route route) : route_(std::move(route)) {}

  int AddMaterial(const Material& m);
  // Adds a primitive (its id is its index); call Finalize when done.
  int Add(Primitive p);
  void AddLamp(const Eigen::Vector3d& position);
  // Builds the BVH and the lamp grid.
  void Finalize(double lamp_range);

  // The closest hit with t in (t_min, t_max); false if none. The ground counts unless
  // `ignore_ground`.
  bool Intersect(const Ray& ray, double t_min, double t_max, Hit* hit) const;
  // True if anything blocks the segment origin + t dir, t in (t_min, t_max).
  bool Occluded(const Ray& ray, double t_min, double t_max) const;

  // Lamps within lamp_range of (x, y): indices into lamps().
  void LampsNear(double x, double y, std::vector<int>* out) const;

  const Route& route() const { return route_; }
  const std::vector<Material>& materials() const { return materials_; }
  const std::vector<Primitive>& primitives() const { return primitives_; }
  const std::vector<StreetLamp>& lamps() const { return lamps_; }
  double lamp_range() const { return lamp_range_; }

 private:
  bool IntersectPrimitive(const Primitive& p, const Ray& ray, double t_min, double t_max,
                          Hit* hit) const;

  Route route_;
  std::vector<Material> materials_;
  std::vector<Primitive> primitives_;
  std::vector<StreetLamp> lamps_;
  Bvh bvh_;
  // Lamp grid: cells of kLampCell metres, CSR lists of lamps within range.
  static constexpr double kLampCell = 8.0;
  double lamp_range_ = 40.0;
  Eigen::Vector2d grid_origin_ = Eigen::Vector2d::Zero();
  int64_t grid_w_ = 0, grid_h_ = 0;
  std::vector<int32_t> cell_start_;
  std::vector<int32_t> cell_lamps_;
};

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_SCENE_H_
