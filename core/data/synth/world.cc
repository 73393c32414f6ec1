#include "core/data/synth/world.h"

#include <algorithm>
#include <cmath>

#include "core/data/synth/random.h"

namespace noctua::synth {
namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

// Populates a scene along its route. One builder per world; not thread-safe.
class WorldBuilder {
 public:
  WorldBuilder(World* world, const SynthOptions& options)
      : w_(*world), o_(options), rng_(HashU64(static_cast<uint64_t>(options.seed), 0x776f726c64)) {}

  void Build();

 private:
  // Geometry helpers -------------------------------------------------------------------
  struct Place {
    Eigen::Vector2d xy;
    double yaw;
  };
  // The point at arclength s, `lateral` metres to the left (side 0) or right (side 1).
  Place At(double s, int side, double lateral) const {
    const RoutePoint p = scene().route().At(s);
    const double sign = side == 0 ? 1.0 : -1.0;
    return {p.position + sign * lateral * p.Left(), p.heading};
  }
  // True when no road comes within `clearance` of the footprint (centre, yaw, half sizes).
  bool Clear(const Eigen::Vector2d& c, double yaw, double hx, double hy, double clearance) const {
    const double cy = std::cos(yaw), sy = std::sin(yaw);
    const int nx = std::max(2, static_cast<int>(std::ceil(hx / 2.0)) + 1);
    const int ny = std::max(2, static_cast<int>(std::ceil(hy / 2.0)) + 1);
    for (int i = 0; i <= nx; ++i) {
      for (int j = 0; j <= ny; ++j) {
        const double lx = -hx + 2 * hx * i / nx, ly = -hy + 2 * hy * j / ny;
        const Eigen::Vector2d p = c + Eigen::Vector2d(cy * lx - sy * ly, sy * lx + cy * ly);
        const RoadCoordinates rc = scene().route().Locate(p.x(), p.y());
        if (rc.near && std::abs(rc.d) < clearance) return false;
      }
    }
    return true;
  }
  Scene& scene() const { return *w_.scene_; }
  const TextureLibrary& tex() const { return w_.textures_; }
  int Pick(TextureUse use) {
    const std::vector<int>& ids = tex().ids(use);
    return ids[static_cast<size_t>(rng_.UniformInt(0, static_cast<int>(ids.size()) - 1))];
  }
  Rgb RandomTint(double amount) {
    return Rgb(static_cast<float>(1 + amount * rng_.Uniform(-1, 1)),
               static_cast<float>(1 + amount * rng_.Uniform(-1, 1)),
               static_cast<float>(1 + amount * rng_.Uniform(-1, 1)));
  }
  Rgb PaintColour() {
    static const Rgb kPaints[] = {
        {0.60f, 0.60f, 0.62f}, {0.05f, 0.05f, 0.06f}, {0.55f, 0.04f, 0.03f}, {0.04f, 0.10f, 0.35f},
        {0.30f, 0.30f, 0.32f}, {0.75f, 0.75f, 0.72f}, {0.08f, 0.25f, 0.10f}, {0.60f, 0.40f, 0.05f}};
    return kPaints[rng_.UniformInt(0, 7)] * static_cast<float>(rng_.Uniform(0.8, 1.15));
  }
  int Mat(int texture, Rgb tint, double mu, double mv, float gloss = 0.0f) {
    Material m;
    m.texture = texture;
    m.tint = tint;
    m.metres_u = mu;
    m.metres_v = mv;
    m.offset_u = rng_.Uniform(0, 50);
    m.offset_v = rng_.Uniform(0, 50);
    m.gloss = gloss;
    return scene().AddMaterial(m);
  }
  int Box(const Eigen::Vector2d& xy, double z0, double yaw, double lx, double ly, double lz,
          int side_mat, int top_mat) {
    Primitive p;
    p.type = PrimitiveType::kBox;
    p.centre = Eigen::Vector3d(xy.x(), xy.y(), z0 + lz / 2);
    p.half = Eigen::Vector3d(lx / 2, ly / 2, lz / 2);
    p.yaw = yaw;
    p.material = side_mat;
    p.top_material = top_mat;
    return scene().Add(p);
  }
  int Cylinder(const Eigen::Vector2d& xy, double z0, double radius, double height, int side_mat,
               int cap_mat) {
    Primitive p;
    p.type = PrimitiveType::kCylinder;
    p.centre = Eigen::Vector3d(xy.x(), xy.y(), z0 + height / 2);
    p.half = Eigen::Vector3d(radius, radius, height / 2);
    p.material = side_mat;
    p.top_material = cap_mat;
    return scene().Add(p);
  }
  int Ellipsoid(const Eigen::Vector3d& c, const Eigen::Vector3d& radii, int mat) {
    Primitive p;
    p.type = PrimitiveType::kEllipsoid;
    p.centre = c;
    p.half = radii;
    p.material = mat;
    p.top_material = mat;
    return scene().Add(p);
  }

  // Materials --------------------------------------------------------------------------
  int FacadeMaterial(double length);
  int RoofMaterial() { return Mat(Pick(TextureUse::kGravel), Rgb(0.5f, 0.5f, 0.5f), 6, 6); }
  int FoliageMaterial() {
    if (rng_.Bernoulli(0.35)) {
      return Mat(Pick(TextureUse::kGrass), Rgb(0.35f, 0.6f, 0.18f) * RandomTint(0.2), 1.5, 1.5);
    }
    return Mat(Pick(TextureUse::kFoliage), RandomTint(0.25), 1.6, 1.6);
  }

  // Objects ----------------------------------------------------------------------------
  void Layout();
  void Kerbs(const Stretch& st, int side);
  void Lamps(const Stretch& st);
  void StreetLamp(double s, int side);
  void Buildings(const Stretch& st, int side, double setback_lo, double setback_hi, double len_lo,
                 double len_hi, double h_lo, double h_hi, double gap_prob);
  void Building(const Place& pl, int side, double length, double depth, double height);
  void Trees(const Stretch& st, int side, double per_metre, double lat_lo, double lat_hi);
  void Tree(const Eigen::Vector2d& xy);
  void Bushes(const Stretch& st, int side, double per_metre, double lat_lo, double lat_hi);
  void Hedge(double s0, double s1, int side, double lateral);
  void Fence(double s0, double s1, int side, double lateral);
  void ParkedVehicles(const Stretch& st, int side, double per_metre);
  void Vehicle(const Place& pl, bool van);
  void Clutter(const Stretch& st, int side, double per_metre);
  void Containers(const Stretch& st, int side);
  void Background(const Stretch& st, int side);
  void Poles(const Stretch& st, int side);

  World& w_;
  const SynthOptions& o_;
  Rng rng_;
};

int WorldBuilder::FacadeMaterial(double length) {
  Material m;
  const double r = rng_.Uniform();
  const std::vector<int>& photos = tex().ids(TextureUse::kFacade);
  if (r < 0.4 && !photos.empty()) {
    // A photographed facade, once across the face (mirrored beyond).
    m.texture = Pick(TextureUse::kFacade);
    m.tint = RandomTint(0.12);
    m.metres_u = std::max(6.0, std::min(length, rng_.Uniform(8, 16)));
    m.metres_v = m.metres_u * tex().texture(m.texture).height() /
                 std::max(1, tex().texture(m.texture).width());
    m.offset_u = rng_.Uniform(0, m.metres_u);
    m.offset_v = 0;
    return scene().AddMaterial(m);
  }
  // Brick or plaster with a grid of windows.
  if (r < 0.7) {
    m.texture = Pick(TextureUse::kBrick);
    m.tint = tex().is_grey(m.texture)
                 ? Rgb(0.55f, 0.28f, 0.2f) * RandomTint(0.25) * static_cast<float>(1.6)
                 : RandomTint(0.2);
    m.metres_u = rng_.Uniform(2.0, 3.5);
    m.metres_v = m.metres_u;
  } else {
    m.texture = Pick(TextureUse::kPlaster);
    m.tint = RandomTint(0.35);
    m.metres_u = rng_.Uniform(3, 6);
    m.metres_v = m.metres_u;
  }
  m.offset_u = rng_.Uniform(0, 10);
  m.offset_v = rng_.Uniform(0, 10);
  m.windows = true;
  m.grid.spacing_u = rng_.Uniform(2.4, 4.2);
  m.grid.spacing_v = rng_.Uniform(2.9, 3.6);
  m.grid.width = m.grid.spacing_u * rng_.Uniform(0.35, 0.7);
  m.grid.height = m.grid.spacing_v * rng_.Uniform(0.35, 0.6);
  m.grid.first_sill = rng_.Uniform(0.8, 1.4);
  m.grid.frame_colour = Rgb(0.04f, 0.04f, 0.04f) * static_cast<float>(rng_.Uniform(0.5, 8));
  return scene().AddMaterial(m);
}

void WorldBuilder::Kerbs(const Stretch& st, int side) {
  const double half = o_.route.road_half_width;
  const int mat = Mat(Pick(TextureUse::kPaving), Rgb(0.9f, 0.9f, 0.88f), 1.0, 1.0);
  // Short straight pieces follow the curves.
  for (double s = st.s0; s < st.s1; s += 2.0) {
    const double len = std::min(2.0, st.s1 - s);
    const Place pl = At(s + len / 2, side, half + 0.1);
    Box(pl.xy, 0.0, pl.yaw, len + 0.02, 0.2, 0.12, mat, mat);
  }
}

void WorldBuilder::StreetLamp(double s, int side) {
  const double half = o_.route.road_half_width;
  const Place base = At(s, side, half + 0.45);
  const double height = rng_.Uniform(6.0, 8.5);
  const int metal =
      Mat(Pick(TextureUse::kMetal), Rgb(0.5f, 0.5f, 0.5f) * RandomTint(0.2), 1, 2, 0.3f);
  Cylinder(base.xy, 0.0, 0.09, height, metal, metal);
  // The arm reaches over the road; the head hangs at its end.
  const double reach = rng_.Uniform(1.2, 2.2);
  const Place head = At(s, side, half + 0.45 - reach);
  const Eigen::Vector2d mid = 0.5 * (base.xy + head.xy);
  Box(mid, height - 0.12, base.yaw + kPi / 2, reach + 0.2, 0.08, 0.08, metal, metal);
  Material glow;
  glow.texture = -1;
  glow.tint = Rgb(0.8f, 0.8f, 0.75f);
  glow.lamp_head = true;
  const int glow_mat = scene().AddMaterial(glow);
  Box(head.xy, height - 0.32, base.yaw, 0.7, 0.32, 0.22, metal, glow_mat);
  scene().AddLamp(Eigen::Vector3d(head.xy.x(), head.xy.y(), height - 0.36));
}

void WorldBuilder::Lamps(const Stretch& st) {
  if (!st.lit) return;
  const bool both = rng_.Bernoulli(0.35);
  int side = rng_.UniformInt(0, 1);
  for (double s = st.s0 + rng_.Uniform(2, 12); s < st.s1;
       s += rng_.Uniform(o_.world.lamp_spacing_min, o_.world.lamp_spacing_max)) {
    StreetLamp(s, side);
    if (both) side = 1 - side;
  }
}

void WorldBuilder::Building(const Place& pl, int side, double length, double depth, double height) {
  if (!Clear(pl.xy, pl.yaw, length / 2, depth / 2,
             o_.route.road_half_width + o_.route.sidewalk_width * 0.5)) {
    return;
  }
  const int facade = FacadeMaterial(length);
  const int roof = RoofMaterial();
  Box(pl.xy, 0.0, pl.yaw, length, depth, height, facade, roof);
  // A shop sign or poster on the ground floor, facing the road.
  if (rng_.Bernoulli(0.55)) {
    const double sign = side == 0 ? -1.0 : 1.0;  // towards the road, in the box's y
    const Eigen::Vector2d left(-std::sin(pl.yaw), std::cos(pl.yaw));
    const double w = std::min(length * 0.8, rng_.Uniform(2.0, 6.0));
    const double h = rng_.Uniform(0.6, 1.4);
    const double along = rng_.Uniform(-0.4, 0.4) * (length - w);
    const Eigen::Vector2d c = pl.xy + sign * (depth / 2 + 0.04) * left +
                              along * Eigen::Vector2d(std::cos(pl.yaw), std::sin(pl.yaw));
    const int poster = Pick(TextureUse::kPoster);
    Material m;
    m.texture = poster;
    m.tint = RandomTint(0.1);
    m.metres_u = w;
    m.metres_v = h;
    m.headlamp_reflector = rng_.Bernoulli(0.3);
    const int mat = scene().AddMaterial(m);
    Box(c, rng_.Uniform(2.4, 3.4), pl.yaw, w, 0.08, h, mat, mat);
  }
}

void WorldBuilder::Buildings(const Stretch& st, int side, double setback_lo, double setback_hi,
                             double len_lo, double len_hi, double h_lo, double h_hi,
                             double gap_prob) {
  const double base = o_.route.road_half_width + o_.route.sidewalk_width;
  double s = st.s0 + rng_.Uniform(0, 4);
  while (s < st.s1) {
    const double len = rng_.Uniform(len_lo, len_hi);
    if (rng_.Uniform() > o_.world.building_density || rng_.Bernoulli(gap_prob)) {
      s += len * rng_.Uniform(0.3, 1.0);
      continue;
    }
    const double depth = rng_.Uniform(6, 14);
    const double setback = rng_.Uniform(setback_lo, setback_hi);
    const Place pl = At(s + len / 2, side, base + setback + depth / 2);
    Building(pl, side, len, depth, rng_.Uniform(h_lo, h_hi));
    s += len + rng_.Uniform(0.0, 2.5);
  }
}

void WorldBuilder::Tree(const Eigen::Vector2d& xy) {
  const int bark = Mat(Pick(TextureUse::kBark), RandomTint(0.2), 0.8, 1.5);
  const double trunk_h = rng_.Uniform(1.8, 3.6);
  const double r = rng_.Uniform(0.12, 0.3);
  Cylinder(xy, 0.0, r, trunk_h + 0.8, bark, bark);
  const int leaves = FoliageMaterial();
  const double cr = rng_.Uniform(1.4, 3.4);
  const int blobs = rng_.UniformInt(1, 3);
  for (int b = 0; b < blobs; ++b) {
    const Eigen::Vector3d c(xy.x() + rng_.Uniform(-0.5, 0.5) * cr,
                            xy.y() + rng_.Uniform(-0.5, 0.5) * cr,
                            trunk_h + cr * rng_.Uniform(0.7, 1.1));
    Ellipsoid(c, Eigen::Vector3d(cr, cr, cr * rng_.Uniform(0.7, 1.3)) * rng_.Uniform(0.7, 1.0),
              leaves);
  }
}

void WorldBuilder::Trees(const Stretch& st, int side, double per_metre, double lat_lo,
                         double lat_hi) {
  const double n_expected = per_metre * o_.world.tree_density * (st.s1 - st.s0);
  const int n = static_cast<int>(n_expected + rng_.Uniform());
  for (int i = 0; i < n; ++i) {
    const Place pl = At(rng_.Uniform(st.s0, st.s1), side, rng_.Uniform(lat_lo, lat_hi));
    if (!Clear(pl.xy, 0, 0.5, 0.5, o_.route.road_half_width + 0.8)) continue;
    Tree(pl.xy);
  }
}

void WorldBuilder::Bushes(const Stretch& st, int side, double per_metre, double lat_lo,
                          double lat_hi) {
  const int n =
      static_cast<int>(per_metre * o_.world.tree_density * (st.s1 - st.s0) + rng_.Uniform());
  for (int i = 0; i < n; ++i) {
    const Place pl = At(rng_.Uniform(st.s0, st.s1), side, rng_.Uniform(lat_lo, lat_hi));
    const double r = rng_.Uniform(0.5, 1.4);
    if (!Clear(pl.xy, 0, r, r, o_.route.road_half_width + 0.6)) continue;
    Ellipsoid(Eigen::Vector3d(pl.xy.x(), pl.xy.y(), r * 0.45),
              Eigen::Vector3d(r * rng_.Uniform(0.9, 1.6), r, r * rng_.Uniform(0.6, 0.9)),
              FoliageMaterial());
  }
}

void WorldBuilder::Hedge(double s0, double s1, int side, double lateral) {
  const int mat = FoliageMaterial();
  const double h = rng_.Uniform(0.8, 1.8), depth = rng_.Uniform(0.6, 1.2);
  for (double s = s0; s < s1; s += 3.0) {
    const double len = std::min(3.0, s1 - s);
    const Place pl = At(s + len / 2, side, lateral + depth / 2);
    if (!Clear(pl.xy, pl.yaw, len / 2, depth / 2, o_.route.road_half_width + 0.5)) continue;
    Box(pl.xy, 0.0, pl.yaw, len + 0.05, depth, h, mat, mat);
  }
}

void WorldBuilder::Fence(double s0, double s1, int side, double lateral) {
  const bool metal = rng_.Bernoulli(0.4);
  const int mat = metal ? Mat(Pick(TextureUse::kMetal), RandomTint(0.3), 2, 2, 0.2f)
                        : Mat(Pick(TextureUse::kPlanks), RandomTint(0.3), 2.5, 1.5);
  const double h = rng_.Uniform(1.0, 2.2);
  for (double s = s0; s < s1; s += 2.5) {
    const double len = std::min(2.5, s1 - s);
    const Place pl = At(s + len / 2, side, lateral);
    if (!Clear(pl.xy, pl.yaw, len / 2, 0.05, o_.route.road_half_width + 0.5)) continue;
    Box(pl.xy, 0.0, pl.yaw, len + 0.02, 0.06, h, mat, mat);
  }
}

void WorldBuilder::Vehicle(const Place& pl, bool van) {
  const Rgb paint = PaintColour();
  const int body = Mat(Pick(TextureUse::kPaint), paint, 2, 2, 0.6f);
  const int glass = Mat(-1, Rgb(0.02f, 0.025f, 0.03f), 1, 1, 0.9f);
  const int rubber = Mat(-1, Rgb(0.015f, 0.015f, 0.015f), 1, 1);
  const double len = van ? rng_.Uniform(4.8, 6.0) : rng_.Uniform(3.8, 4.8);
  const double wid = van ? 2.0 : rng_.Uniform(1.65, 1.85);
  const double body_h = van ? rng_.Uniform(1.6, 2.1) : rng_.Uniform(0.6, 0.8);
  const Eigen::Vector2d fwd(std::cos(pl.yaw), std::sin(pl.yaw));
  // Wheels as dark blocks under the body at both axles.
  for (const double a : {-0.33, 0.33}) {
    Box(pl.xy + a * len * fwd, 0.0, pl.yaw, 0.65, wid - 0.05, 0.55, rubber, rubber);
  }
  Box(pl.xy, 0.3, pl.yaw, len, wid, body_h, body, body);
  if (!van) {
    const double cabin = len * rng_.Uniform(0.45, 0.6);
    Box(pl.xy - rng_.Uniform(0.0, 0.15) * len * fwd, 0.3 + body_h, pl.yaw, cabin, wid - 0.15,
        rng_.Uniform(0.45, 0.6), glass, body);
  } else {
    // Windscreen band.
    Box(pl.xy + (len / 2 - 0.02) * fwd, 0.3 + body_h * 0.55, pl.yaw, 0.06, wid - 0.1, body_h * 0.35,
        glass, glass);
  }
}

void WorldBuilder::ParkedVehicles(const Stretch& st, int side, double per_metre) {
  const double lateral = o_.route.road_half_width + 1.15;
  double s = st.s0 + rng_.Uniform(0, 8);
  while (s < st.s1) {
    if (rng_.Uniform() < per_metre * 7.0 * o_.world.vehicle_density) {
      const bool van = rng_.Bernoulli(0.2);
      Place pl = At(s, side, lateral + rng_.Uniform(-0.1, 0.15));
      pl.yaw += rng_.Uniform(-0.04, 0.04) + (rng_.Bernoulli(0.5) ? 0 : kPi);
      if (Clear(pl.xy, pl.yaw, 2.6, 1.0, o_.route.road_half_width + 0.1)) Vehicle(pl, van);
    }
    s += rng_.Uniform(6.0, 9.0);
  }
}

void WorldBuilder::Clutter(const Stretch& st, int side, double per_metre) {
  const double half = o_.route.road_half_width;
  const int n =
      static_cast<int>(per_metre * o_.world.clutter_density * (st.s1 - st.s0) + rng_.Uniform());
  for (int i = 0; i < n; ++i) {
    const double s = rng_.Uniform(st.s0, st.s1);
    const int kind = rng_.UniformInt(0, 7);
    const Place pl = At(s, side, half + rng_.Uniform(0.6, o_.route.sidewalk_width + 3.0));
    if (!Clear(pl.xy, pl.yaw, 1.0, 1.0, half + 0.4)) continue;
    switch (kind) {
      case 0: {  // rubbish bin
        const int m = Mat(Pick(TextureUse::kMetal), PaintColour() * 1.3f, 1, 1, 0.3f);
        Cylinder(pl.xy, 0, rng_.Uniform(0.25, 0.4), rng_.Uniform(0.8, 1.1), m, m);
        break;
      }
      case 1: {  // crates and boxes
        const int m = rng_.Bernoulli(0.5)
                          ? Mat(Pick(TextureUse::kPlanks), RandomTint(0.3), 1, 1)
                          : Mat(Pick(TextureUse::kPoster), RandomTint(0.1), 0.8, 0.8);
        const double a = rng_.Uniform(0.5, 1.2);
        Box(pl.xy, 0, pl.yaw + rng_.Uniform(-0.6, 0.6), a, a * rng_.Uniform(0.7, 1.3),
            a * rng_.Uniform(0.6, 1.2), m, m);
        break;
      }
      case 2: {  // bench
        const int m = Mat(Pick(TextureUse::kPlanks), RandomTint(0.3), 1.5, 0.5);
        Box(pl.xy, 0.4, pl.yaw, 1.8, 0.5, 0.08, m, m);
        Box(pl.xy, 0.0, pl.yaw, 1.6, 0.4, 0.4, m, m);
        break;
      }
      case 3: {  // bollards
        const int m = Mat(-1, PaintColour(), 1, 1, 0.3f);
        const Eigen::Vector2d f(std::cos(pl.yaw), std::sin(pl.yaw));
        for (int k = 0; k < 4; ++k) Cylinder(pl.xy + 1.4 * k * f, 0, 0.1, 0.9, m, m);
        break;
      }
      case 4: {  // barrier with a striped panel
        const int m = Mat(Pick(TextureUse::kPoster), RandomTint(0.1), 1.5, 0.4);
        Box(pl.xy, 0.5, pl.yaw, 2.0, 0.1, 0.45, m, m);
        break;
      }
      case 5: {  // sign on a post, retro-reflective
        const int pole = Mat(Pick(TextureUse::kMetal), Rgb(0.6f, 0.6f, 0.6f), 1, 2, 0.3f);
        Cylinder(pl.xy, 0, 0.04, 2.4, pole, pole);
        Material m;
        m.texture = Pick(TextureUse::kPoster);
        m.tint = RandomTint(0.1);
        m.metres_u = 0.8;
        m.metres_v = 0.8;
        m.headlamp_reflector = true;
        Box(pl.xy, 1.8, pl.yaw + kPi / 2 + rng_.Uniform(-0.3, 0.3), 0.8, 0.04, 0.7,
            scene().AddMaterial(m), pole);
        break;
      }
      case 6: {  // advertising column or kiosk
        const int m = Mat(Pick(TextureUse::kPoster), RandomTint(0.1), 2.5, 2.5);
        Cylinder(pl.xy, 0, rng_.Uniform(0.5, 0.8), rng_.Uniform(2.2, 3.0), m,
                 Mat(-1, Rgb(0.2f, 0.2f, 0.2f), 1, 1));
        break;
      }
      default: {  // billboard on two legs
        const int m = Mat(Pick(TextureUse::kPoster), RandomTint(0.1), 4, 2.5);
        const int leg = Mat(Pick(TextureUse::kMetal), RandomTint(0.2), 1, 1);
        const Eigen::Vector2d f(std::cos(pl.yaw), std::sin(pl.yaw));
        const Place far = At(s, side, half + rng_.Uniform(4, 9));
        if (!Clear(far.xy, far.yaw, 2.2, 0.3, half + 1.0)) break;
        Cylinder(far.xy + 1.6 * f, 0, 0.08, 2.2, leg, leg);
        Cylinder(far.xy - 1.6 * f, 0, 0.08, 2.2, leg, leg);
        Box(far.xy, 2.2, far.yaw, 4.0, 0.15, 2.4, m, leg);
        break;
      }
    }
  }
}

void WorldBuilder::Containers(const Stretch& st, int side) {
  const double base = o_.route.road_half_width + o_.route.sidewalk_width + rng_.Uniform(1, 4);
  for (double s = st.s0 + rng_.Uniform(0, 6); s < st.s1; s += rng_.Uniform(7, 16)) {
    if (rng_.Bernoulli(0.35)) continue;
    const int m = Mat(Pick(TextureUse::kMetal), RandomTint(0.4), 2.5, 2.6, 0.15f);
    const bool along = rng_.Bernoulli(0.7);
    const double len = rng_.Bernoulli(0.5) ? 6.06 : 12.2;
    Place pl = At(s, side, base + (along ? 1.3 : len / 2) + rng_.Uniform(0, 2));
    if (!along) pl.yaw += kPi / 2;
    if (!Clear(pl.xy, pl.yaw, len / 2, 1.25, o_.route.road_half_width + 1.5)) continue;
    Box(pl.xy, 0, pl.yaw, len, 2.44, 2.6, m, m);
    if (rng_.Bernoulli(0.3))
      Box(pl.xy, 2.6, pl.yaw + rng_.Uniform(-0.05, 0.05), len, 2.44, 2.6,
          Mat(Pick(TextureUse::kMetal), RandomTint(0.4), 2.5, 2.6), m);
  }
}

void WorldBuilder::Poles(const Stretch& st, int side) {
  // Wooden utility poles.
  const int wood = Mat(Pick(TextureUse::kBark), Rgb(1.6f, 1.4f, 1.2f), 0.6, 2.0);
  for (double s = st.s0 + rng_.Uniform(0, 20); s < st.s1; s += rng_.Uniform(30, 45)) {
    const Place pl = At(s, side, o_.route.road_half_width + rng_.Uniform(1.5, 3.0));
    if (!Clear(pl.xy, 0, 0.3, 0.3, o_.route.road_half_width + 0.5)) continue;
    Cylinder(pl.xy, 0, 0.14, rng_.Uniform(8, 10), wood, wood);
  }
}

void WorldBuilder::Background(const Stretch& st, int side) {
  // Large far blocks (and tree lines) so that the horizon is not empty.
  for (double s = st.s0; s < st.s1; s += rng_.Uniform(12, 30)) {
    const double lateral = rng_.Uniform(28, 60);
    const Place pl = At(s, side, lateral);
    if (rng_.Bernoulli(0.4)) {
      if (Clear(pl.xy, 0, 4, 4, o_.route.road_half_width + 12)) Tree(pl.xy);
      continue;
    }
    const double len = rng_.Uniform(10, 30), depth = rng_.Uniform(10, 20);
    if (!Clear(pl.xy, pl.yaw, len / 2, depth / 2, o_.route.road_half_width + 15)) continue;
    Box(pl.xy, 0, pl.yaw + rng_.Uniform(-0.3, 0.3), len, depth, rng_.Uniform(8, 30),
        FacadeMaterial(len), RoofMaterial());
  }
}

void WorldBuilder::Layout() {
  // Stretches with a zone on each side.
  const double total = scene().route().length();
  double s = 0;
  while (s < total) {
    Stretch st;
    st.s0 = s;
    st.s1 = std::min(total, s + rng_.Uniform(35, 90));
    static const Zone kZones[] = {Zone::kUrban, Zone::kUrban,      Zone::kSuburban, Zone::kSuburban,
                                  Zone::kPark,  Zone::kIndustrial, Zone::kOpen};
    st.zone[0] = kZones[rng_.UniformInt(0, 6)];
    st.zone[1] = rng_.Bernoulli(0.55) ? st.zone[0] : kZones[rng_.UniformInt(0, 6)];
    st.lit = !rng_.Bernoulli(o_.world.unlit_fraction);
    for (int side = 0; side < 2; ++side) {
      const Zone z = st.zone[side];
      const bool paved = z == Zone::kUrban || z == Zone::kSuburban;
      st.sidewalk_texture[side] =
          paved ? Pick(TextureUse::kPaving)
                : (rng_.Bernoulli(0.5) ? Pick(TextureUse::kGravel) : Pick(TextureUse::kSoil));
      if (z == Zone::kUrban) {
        st.verge_texture[side] =
            rng_.Bernoulli(0.5) ? Pick(TextureUse::kPaving) : Pick(TextureUse::kCobbles);
        st.verge_tint[side] = RandomTint(0.15);
      } else if (z == Zone::kIndustrial) {
        st.verge_texture[side] =
            rng_.Bernoulli(0.5) ? Pick(TextureUse::kGravel) : Pick(TextureUse::kAsphalt);
        st.verge_tint[side] = tex().is_grey(st.verge_texture[side])
                                  ? Rgb(0.35f, 0.33f, 0.3f) * RandomTint(0.2)
                                  : RandomTint(0.2);
      } else if (z == Zone::kOpen && rng_.Bernoulli(0.5)) {
        st.verge_texture[side] = Pick(TextureUse::kSoil);
        st.verge_tint[side] = RandomTint(0.2);
      } else {
        st.verge_texture[side] = Pick(TextureUse::kGrass);
        st.verge_tint[side] = tex().is_grey(st.verge_texture[side])
                                  ? Rgb(0.22f, 0.36f, 0.10f) * RandomTint(0.25)
                                  : RandomTint(0.2);
      }
    }
    st.kerb = st.zone[0] == Zone::kUrban || st.zone[0] == Zone::kSuburban ||
              st.zone[1] == Zone::kUrban || st.zone[1] == Zone::kSuburban;
    w_.stretches_.push_back(st);
    s = st.s1;
  }

  const double half = o_.route.road_half_width, walk = o_.route.sidewalk_width;
  for (const Stretch& st : w_.stretches_) {
    Lamps(st);
    for (int side = 0; side < 2; ++side) {
      if (st.kerb) Kerbs(st, side);
      switch (st.zone[side]) {
        case Zone::kUrban:
          Buildings(st, side, 0.0, 1.5, 8, 26, 6, 20, 0.1);
          ParkedVehicles(st, side, 0.06);
          Clutter(st, side, 0.08);
          Trees(st, side, 0.015, half + 0.8, half + walk - 0.3);
          Background(st, side);
          break;
        case Zone::kSuburban:
          Buildings(st, side, 4.0, 12.0, 7, 14, 4.5, 9, 0.3);
          if (rng_.Bernoulli(0.5))
            Hedge(st.s0, st.s1, side, half + walk + rng_.Uniform(0.3, 1.5));
          else if (rng_.Bernoulli(0.5))
            Fence(st.s0, st.s1, side, half + walk + rng_.Uniform(0.3, 1.5));
          Trees(st, side, 0.05, half + walk + 1.5, half + walk + 12);
          Bushes(st, side, 0.06, half + walk + 1, half + walk + 8);
          ParkedVehicles(st, side, 0.03);
          Clutter(st, side, 0.04);
          Background(st, side);
          break;
        case Zone::kPark:
          Trees(st, side, 0.12, half + 2.0, half + 30);
          Bushes(st, side, 0.12, half + 1.5, half + 15);
          Clutter(st, side, 0.05);
          if (rng_.Bernoulli(0.4)) Fence(st.s0, st.s1, side, half + rng_.Uniform(1.5, 3.0));
          break;
        case Zone::kIndustrial:
          Buildings(st, side, 5.0, 14.0, 25, 60, 7, 13, 0.2);
          Containers(st, side);
          Fence(st.s0, st.s1, side, half + walk + rng_.Uniform(0.5, 2.0));
          Clutter(st, side, 0.05);
          ParkedVehicles(st, side, 0.02);
          break;
        case Zone::kOpen:
          Poles(st, side);
          Trees(st, side, 0.03, half + 3, half + 35);
          Bushes(st, side, 0.04, half + 2, half + 20);
          Clutter(st, side, 0.02);
          Background(st, side);
          break;
      }
    }
  }
}

void WorldBuilder::Build() {
  GroundStyle& g = w_.ground_;
  g.asphalt = tex().ids(TextureUse::kAsphalt);
  g.gravel = tex().ids(TextureUse::kGravel).front();
  g.grass = tex().ids(TextureUse::kGrass).front();
  g.soil = tex().ids(TextureUse::kSoil).front();
  Layout();
  scene().Finalize(40.0);
}

StatusOr<std::unique_ptr<World>> World::Build(const SynthOptions& options, double route_length) {
  std::unique_ptr<World> world(new World());
  world->seed_ = static_cast<uint64_t>(options.seed);
  world->route_options_ = options.route;
  NOCTUA_ASSIGN_OR_RETURN(world->textures_,
                          TextureLibrary::Load(options.world, world->seed_ ^ 0x746578ULL));
  world->scene_ =
      std::make_unique<Scene>(Route::Build(options.route, route_length, world->seed_, 40.0));
  WorldBuilder builder(world.get(), options);
  builder.Build();
  return world;
}

const Stretch& World::StretchAt(double s) const {
  // Binary search over the stretches' starts.
  auto it = std::upper_bound(stretches_.begin(), stretches_.end(), s,
                             [](double v, const Stretch& st) { return v < st.s0; });
  if (it == stretches_.begin()) return stretches_.front();
  return *(it - 1);
}

}  // namespace noctua::synth
