#include "core/data/synth/preview.h"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>

#include "core/data/image_codec.h"
#include "core/data/synth/random.h"

namespace noctua::synth {
namespace {

double Elevation(const SynthOptions& o, double hour) {
  const int day = o.schedule.day_of_year + static_cast<int>(std::floor(hour / 24.0));
  double e, az;
  SunPosition(o.schedule.latitude_deg, day, hour - 24.0 * std::floor(hour / 24.0), &e, &az);
  return e;
}

}  // namespace

double HourOfSunElevation(const SynthOptions& options, double from_hour, double elevation_deg) {
  const double step = 1.0 / 120.0;  // 30 s
  bool above = Elevation(options, from_hour) > elevation_deg;
  for (double h = from_hour; h < from_hour + 24; h += step) {
    const bool now_above = Elevation(options, h) > elevation_deg;
    if (above && !now_above) return h;
    above = now_above;
  }
  return from_hour + 12;
}

double HourOfSolarMidnight(const SynthOptions& options, double from_hour) {
  double best_h = from_hour, best_e = 1e9;
  for (double h = from_hour; h < from_hour + 24; h += 1.0 / 60.0) {
    const double e = Elevation(options, h);
    if (e < best_e) {
      best_e = e;
      best_h = h;
    }
  }
  return best_h;
}

StatusOr<Image> RenderContactSheet(const Synthesizer& synth, int places, int threads) {
  if (places < 1) return InvalidArgumentError("preview: places must be >= 1");
  const SynthOptions& o = synth.options();
  const RunPlan& teach = synth.runs()[0];
  const double day = teach.start_hour;
  const double dusk = HourOfSunElevation(o, day, -3.0);
  const double night = HourOfSolarMidnight(o, day);
  const double hours[3] = {day, dusk, night};
  const int gutter = 4, w = o.width, h = o.height;
  Image sheet(3 * w + 4 * gutter, places * h + (places + 1) * gutter, 3);
  for (size_t i = 0; i < sheet.size_bytes(); ++i) sheet.data()[i] = 24;
  const int n = static_cast<int>(teach.frames.size());
  for (int p = 0; p < places; ++p) {
    const int frame = places == 1 ? n / 2 : static_cast<int>((n - 1) * (p + 0.5) / places);
    const Keyframe& k = teach.frames[static_cast<size_t>(frame)];
    for (int c = 0; c < 3; ++c) {
      spdlog::info("synth preview: place {} (teach frame {}), hour {:.2f}", p, frame, hours[c]);
      const StereoFrame f =
          synth.RenderAt(k.T_world_vehicle, hours[c], teach.cloudiness, teach.seed,
                         HashU64(teach.seed, 0x707276, p, c), threads);
      const int ox = gutter + c * (w + gutter), oy = gutter + p * (h + gutter);
      for (int y = 0; y < h; ++y) {
        std::copy(f.left.row(y), f.left.row(y) + f.left.row_bytes(),
                  sheet.row(oy + y) + static_cast<size_t>(ox) * 3);
      }
    }
  }
  return sheet;
}

Status WriteContactSheet(const Synthesizer& synth, const std::string& path, int places,
                         int threads) {
  NOCTUA_ASSIGN_OR_RETURN(Image sheet, RenderContactSheet(synth, places, threads));
  return WriteImageFile(path, sheet);
}

}  // namespace noctua::synth
