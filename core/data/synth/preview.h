// The contact sheet of `noctua synth --preview`: the same places along the taught route by
// day, at dusk and at night, side by side (rows: places; columns: the teach run's hour, the
// evening's mid civil twilight (sun 3 degrees below the horizon), and solar midnight), left
// camera images of the configured size, separated by 4-pixel dark gutters.
// Thread-safety: pure functions of the synthesizer.
#ifndef NOCTUA_CORE_DATA_SYNTH_PREVIEW_H_
#define NOCTUA_CORE_DATA_SYNTH_PREVIEW_H_

#include <string>

#include "core/data/image.h"
#include "core/data/synth/synthesizer.h"
#include "core/util/status.h"

namespace noctua::synth {

// The hour (since the teach day's midnight) after `from_hour` at which the sun sinks below
// `elevation_deg`; `from_hour` + 12 if it does not within 24 hours.
double HourOfSunElevation(const SynthOptions& options, double from_hour, double elevation_deg);
// The hour of the lowest sun in the night after `from_hour`.
double HourOfSolarMidnight(const SynthOptions& options, double from_hour);

// `places` >= 1 rows.
StatusOr<Image> RenderContactSheet(const Synthesizer& synth, int places, int threads);
// Renders and writes a PNG (through the project's codec).
Status WriteContactSheet(const Synthesizer& synth, const std::string& path, int places,
                         int threads);

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_PREVIEW_H_
