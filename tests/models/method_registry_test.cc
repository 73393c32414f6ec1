#include "core/models/method_registry.h"

#include <set>
#include <string>

#include <gtest/gtest.h>

namespace noctua {
namespace {

TEST(MethodRegistryTest, EveryNameOfTheIssueParsesAndRoundTrips) {
  const char* names[] = {"featnet", "transnet", "transnet-after-featnet", "joint", "surf",
                         "transnet-surf", "sumlog", "sumlog-e", "mlp-e", "sift", "orb",
                         "xfeat", "xfeat-lighterglue", "disk-lightglue",
                         "aliked-lightglue"};
  std::set<Method> seen;
  for (const char* n : names) {
    StatusOr<Method> m = ParseMethod(n);
    ASSERT_TRUE(m.ok()) << n;
    EXPECT_EQ(MethodName(*m), n);
    EXPECT_EQ(GetMethodInfo(*m).method, *m);
    seen.insert(*m);
  }
  EXPECT_EQ(seen.size(), 15u);
  EXPECT_EQ(AllMethods().size(), 15u);
}

TEST(MethodRegistryTest, UnknownNameListsTheValidOnes) {
  StatusOr<Method> m = ParseMethod("featnt");
  ASSERT_FALSE(m.ok());
  EXPECT_EQ(m.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(m.status().message().find("transnet-after-featnet"), std::string::npos);
}

TEST(MethodRegistryTest, ListsParseWithSpacesAndRejectDuplicatesAndEmpties) {
  StatusOr<std::vector<Method>> l = ParseMethodList("featnet, joint,sift");
  ASSERT_TRUE(l.ok()) << l.status();
  EXPECT_EQ(*l, (std::vector<Method>{Method::kFeatNet, Method::kJoint, Method::kSift}));
  EXPECT_FALSE(ParseMethodList("featnet,featnet").ok());
  EXPECT_FALSE(ParseMethodList("featnet,").ok());
  EXPECT_FALSE(ParseMethodList("").ok());
  StatusOr<std::vector<Method>> all = ParseMethodList("all");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->size(), 15u);
}

TEST(MethodRegistryTest, NetworksAndLossesMatchTable1) {
  const MethodInfo& featnet = GetMethodInfo(Method::kFeatNet);
  EXPECT_EQ(featnet.transform, ImageTransform::kNone);
  EXPECT_TRUE(featnet.uses_featnet());
  ASSERT_EQ(featnet.num_stages, 1);
  EXPECT_TRUE(featnet.stages[0].train_featnet);
  EXPECT_TRUE(featnet.stages[0].losses.pose && featnet.stages[0].losses.keypoint);
  EXPECT_FALSE(featnet.stages[0].losses.style || featnet.stages[0].losses.content);

  const MethodInfo& transnet = GetMethodInfo(Method::kTransNet);
  EXPECT_TRUE(transnet.uses_transnet());
  EXPECT_TRUE(transnet.needs_pretrained_featnet);
  EXPECT_TRUE(transnet.stages[0].losses.style && transnet.stages[0].losses.content);
  EXPECT_FALSE(transnet.stages[0].losses.pose || transnet.stages[0].losses.keypoint);
  EXPECT_FALSE(transnet.stages[0].train_featnet);

  const MethodInfo& two = GetMethodInfo(Method::kTransNetAfterFeatNet);
  ASSERT_EQ(two.num_stages, 2);
  EXPECT_TRUE(two.stages[0].train_featnet && !two.stages[0].train_transform);
  EXPECT_TRUE(!two.stages[1].train_featnet && two.stages[1].train_transform);
  EXPECT_TRUE(two.stages[1].losses.style && two.stages[1].losses.pose);

  const MethodInfo& joint = GetMethodInfo(Method::kJoint);
  EXPECT_TRUE(joint.stages[0].train_featnet && joint.stages[0].train_transform);
  const LossSet& jl = joint.stages[0].losses;
  EXPECT_TRUE(jl.style && jl.content && jl.pose && jl.keypoint && !jl.surf);

  const MethodInfo& tsurf = GetMethodInfo(Method::kTransNetSurf);
  EXPECT_EQ(tsurf.features, FeatureSource::kSurf);
  EXPECT_TRUE(tsurf.stages[0].losses.surf && tsurf.stages[0].losses.style);

  for (Method m : {Method::kSumLog, Method::kSumLogE, Method::kMlpE}) {
    const MethodInfo& c = GetMethodInfo(m);
    EXPECT_TRUE(c.uses_colourspace()) << c.name;
    EXPECT_TRUE(c.transform_both_images) << c.name;
    EXPECT_TRUE(c.needs_pretrained_featnet) << c.name;
    EXPECT_FALSE(c.stages[0].train_featnet) << c.name;
    EXPECT_TRUE(c.stages[0].losses.pose && c.stages[0].losses.keypoint) << c.name;
  }
  for (Method m : {Method::kSurf, Method::kSift, Method::kOrb, Method::kXFeat,
                   Method::kXFeatLighterGlue, Method::kDiskLightGlue,
                   Method::kAlikedLightGlue}) {
    EXPECT_FALSE(GetMethodInfo(m).trained());
    EXPECT_FALSE(GetMethodInfo(m).uses_featnet());
  }
  EXPECT_EQ(GetMethodInfo(Method::kTransNetAfterFeatNet).table_row, "TransNet <- FeatNet");
}

}  // namespace
}  // namespace noctua
