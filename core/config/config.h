// NoctuaConfig: every option of every module, in one tree, read from a JSON file.
//
// Defaults are the paper's values (see each section's header). A config file sets any subset
// of fields; `--set path=value` flags override single fields after the file. Unknown fields,
// wrong types and invalid values are INVALID_ARGUMENT errors naming the field.
// `noctua config` prints the full tree with defaults and help.
#ifndef NOCTUA_CORE_CONFIG_CONFIG_H_
#define NOCTUA_CORE_CONFIG_CONFIG_H_

#include <string>
#include <vector>

#include "core/data/data_options.h"
#include "core/data/synth/synth_options.h"
#include "core/features/feature_options.h"
#include "core/geometry/camera_options.h"
#include "core/geometry/ransac.h"
#include "core/models/model_options.h"
#include "core/train/train_options.h"
#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

struct NoctuaConfig {
  CameraOptions camera;
  RansacOptions ransac;
  TrainOptions train;
  DataOptions data;
  SynthOptions synth;
  FeatureOptions features;
  ModelOptions models;
  InferenceOptions inference;

  // Checks every section; the first problem found, naming its field.
  Status Validate() const;
  void VisitFields(FieldVisitor& v);
};

// Defaults, then the file at `path` (if not empty), then each override, then Validate().
StatusOr<NoctuaConfig> LoadConfig(const std::string& path,
                                  const std::vector<std::string>& overrides = {});

// Parses config JSON text (origin names it in errors) over the defaults and validates.
StatusOr<NoctuaConfig> ParseConfig(const std::string& json_text, const std::string& origin);

}  // namespace noctua

#endif  // NOCTUA_CORE_CONFIG_CONFIG_H_
