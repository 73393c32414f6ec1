// Test scenes with exactly known geometry for the SURF tests: Gaussian blob images and a
// ray-traced stereo rig in a textured room (planes at known places), so that the true relative
// pose and the true disparity of every pixel are known.
#ifndef NOCTUA_TESTS_SURF_SYNTHETIC_SCENE_H_
#define NOCTUA_TESTS_SURF_SYNTHETIC_SCENE_H_

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "core/geometry/se3.h"
#include "core/geometry/stereo_camera.h"

namespace noctua::testing {

struct Blob {
  double x, y;       // pixels
  double sigma;      // pixels
  double amplitude;  // added to the background (negative: a dark blob)
};

// CV_32FC1 image of `background` plus the blobs, each blob's Gaussian integrated over the pixel
// area (exact, through erf).
cv::Mat RenderBlobs(int width, int height, double background, const std::vector<Blob>& blobs);

// A rectangle of a plane: points origin + a u_axis + b v_axis with |a| <= half_u, |b| <= half_v
// (unbounded when a half extent is 0), textured with seeded blob noise of coordinates (a, b).
struct TexturedRect {
  Eigen::Vector3d origin;
  Eigen::Vector3d u_axis;  // unit
  Eigen::Vector3d v_axis;  // unit, orthogonal to u_axis
  double half_u = 0, half_v = 0;
  double base = 0.5;  // mean brightness
  uint64_t seed = 1;
};

// A closed room (floor, ceiling, two side walls, a back wall) with a box face in front, in the
// source left-camera frame (x right, y down, z forward).
std::vector<TexturedRect> RoomScene();

struct RenderedStereo {
  cv::Mat left, right;  // CV_8UC1
  cv::Mat disparity;    // CV_32FC1: true left-reference disparity at each pixel centre
};

// Renders the stereo pair of the camera whose left camera frame is related to the scene (source
// camera) frame by T_camera_scene (p_camera = T p_scene). Each pixel averages 3 x 3 rays.
RenderedStereo RenderStereo(const std::vector<TexturedRect>& scene, const StereoCamera& camera,
                            int width, int height, const SE3& T_camera_scene);

// The 128 x 96 rig the tests use: fu = fv = 100, cu = 63.5, cv = 47.5, baseline 0.4 m.
StereoCalibration TestCalibration();

}  // namespace noctua::testing

#endif  // NOCTUA_TESTS_SURF_SYNTHETIC_SCENE_H_
