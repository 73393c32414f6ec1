// The textures one world is built from: photographs shipped by Debian packages (decoded with
// the project's image codec) and seeded procedural variants, grouped by what they may cover.
// docs/synth.md lists every photograph with its package and licence; kPhotoSources below is
// that list in code.
// Thread-safety: immutable after Load.
#ifndef NOCTUA_CORE_DATA_SYNTH_TEXTURE_LIBRARY_H_
#define NOCTUA_CORE_DATA_SYNTH_TEXTURE_LIBRARY_H_

#include <cstdint>
#include <string>
#include <vector>

#include "core/data/synth/synth_options.h"
#include "core/data/synth/texture.h"
#include "core/util/status.h"

namespace noctua::synth {

enum class TextureUse {
  kFacade,  // building walls
  kPoster,  // posters, shop signs, billboards, advert panels
  kBrick,   // brick walls (grey photo, tinted)
  kGrass,   // lawns, verges, hedges (grey photo, tinted green)
  kGravel,  // shoulders, paths
  kAsphalt,
  kPaving,
  kPlaster,
  kPlanks,
  kBark,
  kFoliage,
  kMetal,
  kCobbles,
  kSoil,
  kPaint,
};

// One photograph: file, the Debian package that ships it, its licence, the crop used and
// what it textures.
struct PhotoSource {
  const char* file;     // relative to the package's data directory
  bool skimage;         // python3-skimage's data directory (else opencv-doc's)
  const char* licence;  // as the package's copyright file or docstring states it
  double crop[4];       // x0, y0, x1, y1 as fractions of the image
  TextureUse use;
};
extern const PhotoSource kPhotoSources[];
extern const int kNumPhotoSources;

class TextureLibrary {
 public:
  // Decodes the photographs (when options.use_photos) and draws the procedural textures
  // from `seed`. NOT_FOUND naming the file and the package when a photograph is missing.
  static StatusOr<TextureLibrary> Load(const SynthWorldOptions& options, uint64_t seed);

  const Texture& texture(int id) const { return textures_[static_cast<size_t>(id)]; }
  int size() const { return static_cast<int>(textures_.size()); }
  // The ids of textures for `use` (never empty: procedural stand-ins fill every use).
  const std::vector<int>& ids(TextureUse use) const;
  // True for photographs stored as grey (to be tinted by the material).
  bool is_grey(int id) const { return grey_[static_cast<size_t>(id)]; }

 private:
  int Add(Texture t, TextureUse use, bool grey);
  std::vector<Texture> textures_;
  std::vector<bool> grey_;
  std::vector<std::vector<int>> by_use_;
};

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_TEXTURE_LIBRARY_H_
