#include "core/features/feature_matching.h"

#include <gtest/gtest.h>

#include <bitset>
#include <cmath>
#include <opencv2/core.hpp>
#include <random>

namespace noctua {
namespace {

cv::Mat Rows(const std::vector<std::vector<float>>& rows) {
  cv::Mat m(static_cast<int>(rows.size()), static_cast<int>(rows[0].size()), CV_32FC1);
  for (size_t i = 0; i < rows.size(); ++i) {
    for (size_t j = 0; j < rows[i].size(); ++j)
      m.at<float>(static_cast<int>(i), static_cast<int>(j)) = rows[i][j];
  }
  return m;
}

TEST(FeatureMatchingTest, RatioTestKeepsDistinctNearestNeighbours) {
  const cv::Mat train = Rows({{0, 0}, {10, 0}, {0, 10}, {10.5f, 0}});
  // Query 0 is near train 0 (next: 10 away), query 1 sits between train 1 and 3 (ambiguous),
  // query 2 is near train 2.
  const cv::Mat query = Rows({{0.5f, 0}, {10.25f, 0}, {0, 9}});
  StatusOr<std::vector<FeatureMatch>> m = RatioTestMatch(query, train, 0.7);
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(m->size(), 2u);
  EXPECT_EQ((*m)[0].query, 0);
  EXPECT_EQ((*m)[0].train, 0);
  EXPECT_NEAR((*m)[0].distance, 0.5, 1e-6);
  EXPECT_EQ((*m)[1].query, 2);
  EXPECT_EQ((*m)[1].train, 2);
  EXPECT_NEAR((*m)[1].distance, 1.0, 1e-6);
  // The ratio is on distances, not squared distances: query 0 has 0.5 / 9.5 = 0.053, query 2
  // has 1 / 9 = 0.111.
  StatusOr<std::vector<FeatureMatch>> strict = RatioTestMatch(query, train, 0.1);
  ASSERT_TRUE(strict.ok());
  ASSERT_EQ(strict->size(), 1u);
  EXPECT_EQ((*strict)[0].query, 0);
  StatusOr<std::vector<FeatureMatch>> looser = RatioTestMatch(query, train, 0.12);
  ASSERT_TRUE(looser.ok());
  EXPECT_EQ(looser->size(), 2u);
}

TEST(FeatureMatchingTest, ClassesRestrictCandidates) {
  const cv::Mat train = Rows({{0, 0}, {1, 0}, {5, 5}});
  const cv::Mat query = Rows({{0.55f, 0}});
  // Without classes, train 1 is nearest but train 0 is too close behind: rejected.
  StatusOr<std::vector<FeatureMatch>> plain = RatioTestMatch(query, train, 0.7);
  ASSERT_TRUE(plain.ok());
  EXPECT_TRUE(plain->empty());
  // With classes, train 0 is not a candidate: train 1 against train 2 passes.
  StatusOr<std::vector<FeatureMatch>> signed_match =
      RatioTestMatch(query, train, 0.7, {1}, {-1, 1, 1});
  ASSERT_TRUE(signed_match.ok());
  ASSERT_EQ(signed_match->size(), 1u);
  EXPECT_EQ((*signed_match)[0].train, 1);
  // A single candidate cannot be ratio-tested.
  StatusOr<std::vector<FeatureMatch>> single = RatioTestMatch(query, train, 0.7, {1}, {-1, 1, -1});
  ASSERT_TRUE(single.ok());
  EXPECT_TRUE(single->empty());
}

TEST(FeatureMatchingTest, MatchesRandomDescriptorsToTheirNoisyCopies) {
  std::mt19937 rng(3);
  std::normal_distribution<float> n(0, 1);
  cv::Mat train(200, 64, CV_32FC1), query(200, 64, CV_32FC1);
  for (int i = 0; i < 200; ++i) {
    for (int j = 0; j < 64; ++j) {
      train.at<float>(i, j) = n(rng);
      query.at<float>((i * 7) % 200, j) = train.at<float>(i, j) + 0.05f * n(rng);
    }
  }
  StatusOr<std::vector<FeatureMatch>> m = RatioTestMatch(query, train, 0.7);
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(m->size(), 200u);
  for (const FeatureMatch& f : *m) {
    EXPECT_EQ(f.query, (f.train * 7) % 200);
    EXPECT_NEAR(f.distance, cv::norm(query.row(f.query), train.row(f.train)), 1e-4);
  }
}

TEST(FeatureMatchingTest, HammingCountsBits) {
  std::mt19937 rng(4);
  cv::Mat train(50, 32, CV_8UC1), query(50, 32, CV_8UC1);
  for (int i = 0; i < 50; ++i) {
    for (int j = 0; j < 32; ++j) train.at<uint8_t>(i, j) = static_cast<uint8_t>(rng());
  }
  // Each query is its train row with a few bits flipped.
  train.copyTo(query);
  for (int i = 0; i < 50; ++i) {
    for (int k = 0; k <= i % 5; ++k)
      query.at<uint8_t>(i, (7 * k) % 32) ^= static_cast<uint8_t>(1 << k);
  }
  StatusOr<std::vector<FeatureMatch>> m = RatioTestMatchHamming(query, train, 0.7);
  ASSERT_TRUE(m.ok());
  ASSERT_EQ(m->size(), 50u);
  for (const FeatureMatch& f : *m) {
    EXPECT_EQ(f.query, f.train);
    int bits = 0;
    for (int j = 0; j < 32; ++j) {
      bits += static_cast<int>(
          std::bitset<8>(query.at<uint8_t>(f.query, j) ^ train.at<uint8_t>(f.train, j)).count());
    }
    EXPECT_EQ(f.distance, bits);
    EXPECT_EQ(bits, f.query % 5 + 1);
  }
}

TEST(FeatureMatchingTest, RejectsMalformedInput) {
  const cv::Mat a(3, 4, CV_32FC1, cv::Scalar(0));
  const cv::Mat b(3, 5, CV_32FC1, cv::Scalar(0));
  EXPECT_EQ(RatioTestMatch(a, b, 0.7).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(RatioTestMatch(a, a, 0.7, {1, 1}, {1, 1, 1}).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(RatioTestMatch(a, a, 0.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(RatioTestMatchHamming(a, a, 0.7).status().code(), StatusCode::kInvalidArgument);
  StatusOr<std::vector<FeatureMatch>> empty = RatioTestMatch(cv::Mat(), a, 0.7);
  ASSERT_TRUE(empty.ok());
  EXPECT_TRUE(empty->empty());
}

}  // namespace
}  // namespace noctua
