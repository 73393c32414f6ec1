#include "core/data/synth/texture_library.h"

#include <fmt/format.h>

#include "core/data/image_codec.h"
#include "core/data/synth/procedural_textures.h"
#include "core/data/synth/random.h"

namespace noctua::synth {

namespace {
constexpr const char* kOpenCvLicence =
    "Apache-2.0 AND BSD-3-Clause (opencv-doc, debian/copyright 'Files: *')";
constexpr const char* kCc0 = "CC0-1.0 (skimage.data docstring)";
constexpr const char* kPublicDomain = "public domain (skimage.data docstring)";
constexpr int kNumUses = static_cast<int>(TextureUse::kPaint) + 1;
}  // namespace

// Keep in step with the table in docs/synth.md.
const PhotoSource kPhotoSources[] = {
    // Street facades (crops keep walls and windows, no sky).
    {"leuvenA.jpg", false, kOpenCvLicence, {0.00, 0.05, 0.28, 0.74}, TextureUse::kFacade},
    {"leuvenA.jpg", false, kOpenCvLicence, {0.63, 0.16, 1.00, 0.70}, TextureUse::kFacade},
    {"leuvenB.jpg", false, kOpenCvLicence, {0.00, 0.05, 0.55, 0.72}, TextureUse::kFacade},
    {"building.jpg", false, kOpenCvLicence, {0.20, 0.00, 1.00, 0.56}, TextureUse::kFacade},
    {"home.jpg", false, kOpenCvLicence, {0.22, 0.56, 1.00, 1.00}, TextureUse::kFacade},
    {"graf1.png", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kFacade},
    {"graf3.png", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kFacade},
    // The Leuven cobblestones, for squares and driveways.
    {"leuvenA.jpg", false, kOpenCvLicence, {0.05, 0.80, 0.95, 1.00}, TextureUse::kCobbles},
    // Posters, shop fronts, billboards.
    {"baboon.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"fruits.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"starry_night.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"butterfly.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"squirrel_cls.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"chicky_512.png", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"apple.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"orange.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"HappyFish.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"smarties.png", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"rubberwhale1.png", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"board.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"aero1.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"aloeL.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"aloeL.jpg", false, kOpenCvLicence, {0.0, 0.0, 0.3, 0.35}, TextureUse::kFacade},
    {"cards.png", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"ela_original.jpg", false, kOpenCvLicence, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"coffee.png", true, kCc0, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"chelsea.png", true, kCc0, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"astronaut.png", true, kPublicDomain, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    {"rocket.jpg", true, kPublicDomain, {0.0, 0.0, 1.0, 1.0}, TextureUse::kPoster},
    // The CC0 material photographs (grey; materials tint them).
    {"brick.png", true, kCc0, {0.0, 0.0, 1.0, 1.0}, TextureUse::kBrick},
    {"grass.png", true, kCc0, {0.0, 0.0, 1.0, 1.0}, TextureUse::kGrass},
    {"gravel.png", true, kCc0, {0.0, 0.0, 1.0, 1.0}, TextureUse::kGravel},
};
const int kNumPhotoSources = static_cast<int>(sizeof(kPhotoSources) / sizeof(kPhotoSources[0]));

int TextureLibrary::Add(Texture t, TextureUse use, bool grey) {
  textures_.push_back(std::move(t));
  grey_.push_back(grey);
  const int id = static_cast<int>(textures_.size()) - 1;
  by_use_[static_cast<size_t>(use)].push_back(id);
  return id;
}

const std::vector<int>& TextureLibrary::ids(TextureUse use) const {
  return by_use_[static_cast<size_t>(use)];
}

StatusOr<TextureLibrary> TextureLibrary::Load(const SynthWorldOptions& options, uint64_t seed) {
  TextureLibrary lib;
  lib.by_use_.resize(kNumUses);
  if (options.use_photos) {
    for (int i = 0; i < kNumPhotoSources; ++i) {
      const PhotoSource& src = kPhotoSources[i];
      const std::string dir = src.skimage ? options.skimage_data_dir : options.opencv_data_dir;
      const std::string path = dir + "/" + src.file;
      StatusOr<Image> image = ReadImageFile(path);
      if (!image.ok()) {
        return Status(image.status().code(),
                      fmt::format("texture photograph {} (Debian package {}; run "
                                  "tools/install-deps.sh, or set synth.world.use_photos=false): {}",
                                  path, src.skimage ? "python3-skimage" : "opencv-doc",
                                  image.status().message()));
      }
      const bool grey = image->channels() == 1;
      Image cropped = Crop(*image, src.crop[0], src.crop[1], src.crop[2], src.crop[3]);
      cropped = DownsampleToFit(cropped, options.texture_max_size);
      lib.Add(Texture(cropped, WrapMode::kMirror, src.file), src.use, grey);
    }
  }
  // Procedural variants: several seeds per kind so that no two stretches repeat.
  struct Proc {
    ProceduralKind kind;
    TextureUse use;
    int count;
    int size;
  };
  const Proc procs[] = {
      {ProceduralKind::kAsphalt, TextureUse::kAsphalt, 3, 512},
      {ProceduralKind::kPaving, TextureUse::kPaving, 3, 256},
      {ProceduralKind::kPlaster, TextureUse::kPlaster, 4, 256},
      {ProceduralKind::kBrick, TextureUse::kBrick, 3, 256},
      {ProceduralKind::kPlanks, TextureUse::kPlanks, 3, 256},
      {ProceduralKind::kBark, TextureUse::kBark, 2, 128},
      {ProceduralKind::kFoliage, TextureUse::kFoliage, 4, 256},
      {ProceduralKind::kMetalRibs, TextureUse::kMetal, 3, 256},
      {ProceduralKind::kCobbles, TextureUse::kCobbles, 2, 256},
      {ProceduralKind::kSoil, TextureUse::kSoil, 2, 256},
      {ProceduralKind::kPaint, TextureUse::kPaint, 1, 64},
      {ProceduralKind::kPoster, TextureUse::kPoster, 10, 128},
      // Stand-ins so that every use has a texture without the photographs.
      {ProceduralKind::kPlaster, TextureUse::kFacade, 2, 256},
      {ProceduralKind::kFoliage, TextureUse::kGrass, options.use_photos ? 0 : 1, 256},
      {ProceduralKind::kCobbles, TextureUse::kGravel, options.use_photos ? 0 : 1, 256},
  };
  for (const Proc& p : procs) {
    for (int k = 0; k < p.count; ++k) {
      const uint64_t s = HashU64(seed, static_cast<uint64_t>(p.kind), static_cast<uint64_t>(p.use),
                                 static_cast<uint64_t>(k));
      Image image = MakeProceduralTexture(p.kind, p.size, s);
      const WrapMode wrap =
          p.kind == ProceduralKind::kPoster ? WrapMode::kMirror : WrapMode::kRepeat;
      lib.Add(Texture(image, wrap, fmt::format("{}_{}", ProceduralKindName(p.kind), k)), p.use,
              p.kind == ProceduralKind::kPaint);
    }
  }
  return lib;
}

}  // namespace noctua::synth
