// The camera behind the lens: auto exposure (time first, then analogue gain, up to their
// limits), motion blur over the exposure from the vehicle's motion and each pixel's depth,
// vignetting, photon shot noise (Poisson), read noise, gain, quantiser and row noise, bloom
// around over-exposed lights, and the sRGB tone curve to 8 bits. In the dark the exposure
// runs out and the gain amplifies every noise source, as in a real camera.
// Noise values are hashed from (key, pixel, channel): the same inputs always give the same
// image, whatever the thread count.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_DATA_SYNTH_SENSOR_H_
#define NOCTUA_CORE_DATA_SYNTH_SENSOR_H_

#include <Eigen/Core>
#include <cstdint>

#include "core/data/image.h"
#include "core/data/synth/renderer.h"
#include "core/data/synth/synth_options.h"

namespace noctua::synth {

struct Exposure {
  double time_s = 1e-3;
  double gain = 1.0;
  // Normalised signal per unit radiance: time * sensitivity * gain / full well.
  double Scale(const SynthSensorOptions& o) const {
    return time_s * o.electrons_per_radiance_second * gain / o.full_well;
  }
};

// Metering on the mean luminance of `radiance` (centre-weighted).
Exposure AutoExposure(const RadianceImage& radiance, const SynthSensorOptions& options);

// The camera's motion during the exposure, for motion blur.
struct CameraMotion {
  Eigen::Vector3d velocity_camera = Eigen::Vector3d::Zero();  // m/s in the camera frame
  double fu = 1, fv = 1, cu = 0, cv = 0;
};

// An 8-bit RGB image from linear radiance. `motion` null or options.motion_blur false: no
// blur. `noise_key` selects the noise (use a different key per image).
Image Develop(const RadianceImage& radiance, const FloatImage& depth, const Exposure& exposure,
              const CameraMotion* motion, const SynthSensorOptions& options, uint64_t noise_key);

}  // namespace noctua::synth

#endif  // NOCTUA_CORE_DATA_SYNTH_SENSOR_H_
