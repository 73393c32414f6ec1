#include "core/train/figure.h"

#include <algorithm>
#include <cstring>

#include <ATen/ATen.h>
#include <fmt/format.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <torch/utils.h>

#include "core/inference/pair_inference.h"
#include "core/inference/tensor_mat.h"
#include "core/train/training_step.h"

namespace noctua {
namespace {

// (H, W) -> heat map (min..max stretched), RGB.
cv::Mat Heat(const at::Tensor& hw) {
  at::Tensor x = hw.detach().to(at::kCPU, at::kFloat);
  const float lo = x.min().item<float>(), hi = x.max().item<float>();
  x = ((x - lo) / std::max(1e-12f, hi - lo) * 255.0).round().to(at::kByte).contiguous();
  cv::Mat grey(static_cast<int>(x.size(0)), static_cast<int>(x.size(1)), CV_8UC1);
  std::memcpy(grey.data, x.data_ptr(), static_cast<size_t>(x.numel()));
  cv::Mat bgr, rgb;
  cv::applyColorMap(grey, bgr, cv::COLORMAP_INFERNO);
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return rgb;
}

// The detector logits after the per-cell (16 x 16) spatial softmax: what the keypoints are
// the expectation of.
at::Tensor CellSoftmax(const at::Tensor& logits_hw, int64_t cell) {
  const int64_t h = logits_hw.size(0), w = logits_hw.size(1);
  at::Tensor x = logits_hw.reshape({h / cell, cell, w / cell, cell}).permute({0, 2, 1, 3});
  x = x.reshape({h / cell, w / cell, cell * cell}).softmax(-1);
  return x.reshape({h / cell, w / cell, cell, cell}).permute({0, 2, 1, 3}).reshape({h, w});
}

void Label(cv::Mat& m, const std::string& text) {
  cv::putText(m, text, cv::Point(4, 14), cv::FONT_HERSHEY_SIMPLEX, 0.4, cv::Scalar(0, 0, 0), 3);
  cv::putText(m, text, cv::Point(4, 14), cv::FONT_HERSHEY_SIMPLEX, 0.4,
              cv::Scalar(255, 255, 255), 1);
}

}  // namespace

StatusOr<Image> RenderPairFigure(ModelBundle& bundle, const PairBatch& batch,
                                 const NoctuaConfig& config, const FigureOptions& options) {
  if (!bundle.featnet) {
    return FailedPreconditionError("figure: the method has no FeatNet (no detector maps)");
  }
  const int64_t i = options.pair;
  if (i < 0 || i >= batch.source_left.size(0)) {
    return InvalidArgumentError(fmt::format("figure: pair {} of a batch of {}", i,
                                            batch.source_left.size(0)));
  }
  torch::NoGradGuard no_grad;
  bundle.SetTraining(false);
  const at::Device dev = bundle.device;
  const at::Tensor src = batch.source_left.narrow(0, i, 1).to(dev);
  const at::Tensor tgt = batch.target_left.narrow(0, i, 1).to(dev);
  NOCTUA_ASSIGN_OR_RETURN(PairForward f, ForwardPair(bundle, src, tgt, true));

  PairInferenceInputs in;
  in.source_left = batch.source_left.narrow(0, i, 1);
  in.target_left = batch.target_left.narrow(0, i, 1);
  in.source_disparity = batch.source_disparity.narrow(0, i, 1);
  in.target_disparity = batch.target_disparity.narrow(0, i, 1);
  NOCTUA_ASSIGN_OR_RETURN(in.calibration, BatchCalibration(batch.calibration.narrow(0, i, 1)));
  NOCTUA_ASSIGN_OR_RETURN(std::vector<PoseEstimate> r,
                          InferPairs(bundle, in, config, config.ransac));

  const int w = static_cast<int>(src.size(3)), h = static_cast<int>(src.size(2));
  cv::Mat canvas(3 * h, 3 * w, CV_8UC3, cv::Scalar(32, 32, 32));
  auto place = [&](const cv::Mat& m, int row, int col, const std::string& label) {
    cv::Mat tile = m.clone();
    Label(tile, label);
    tile.copyTo(canvas(cv::Rect(col * w, row * h, w, h)));
  };
  place(TensorToMat8(src[0]), 0, 0, "source (day)");
  place(TensorToMat8(tgt[0]), 0, 1, "target (night)");
  const bool transformed = bundle.info().transform != ImageTransform::kNone;
  place(TensorToMat8(f.target_input[0].expand({3, h, w})), 0, 2,
        transformed ? "target, transformed" : "target (no transform)");
  place(Heat(f.source.scores[0][0]), 1, 0, "source scores");
  place(Heat(f.target.scores[0][0]), 1, 1, "target scores");
  place(Heat(CellSoftmax(f.target.detector[0][0], 16)), 1, 2, "target detector");

  // Row 3: the pair side by side with the matches.
  cv::Mat pair_row = canvas(cv::Rect(0, 2 * h, 2 * w, h));
  TensorToMat8(src[0]).copyTo(pair_row(cv::Rect(0, 0, w, h)));
  TensorToMat8(tgt[0]).copyTo(pair_row(cv::Rect(w, 0, w, h)));
  const PoseEstimate& m = r[0];
  const size_t n = m.source_points.size();
  const size_t stride = std::max<size_t>(1, n / static_cast<size_t>(std::max(1, options.max_lines)));
  int inliers = 0;
  for (size_t k = 0; k < n; k += stride) {
    const bool inlier = k < m.inlier_mask.size() && m.inlier_mask[k];
    inliers += inlier;
    const cv::Point p(static_cast<int>(m.source_points[k].x()),
                      static_cast<int>(m.source_points[k].y()));
    const cv::Point q(static_cast<int>(m.target_points[k].x()) + w,
                      static_cast<int>(m.target_points[k].y()));
    cv::line(pair_row, p, q, inlier ? cv::Scalar(40, 220, 40) : cv::Scalar(220, 40, 40), 1,
             cv::LINE_AA);
  }
  Label(pair_row, fmt::format("{} matches, {} RANSAC inliers ({})", n, m.inliers,
                              m.localized() ? "localized" : "not localized"));
  cv::Mat info = canvas(cv::Rect(2 * w, 2 * h, w, h));
  Label(info, std::string(bundle.info().table_row));

  Image out(canvas.cols, canvas.rows, 3);
  for (int y = 0; y < canvas.rows; ++y) {
    std::memcpy(out.row(y), canvas.ptr(y), out.row_bytes());
  }
  return out;
}

}  // namespace noctua
