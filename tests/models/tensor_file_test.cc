#include "core/models/tensor_file.h"

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "tests/models/test_util.h"

namespace noctua {
namespace {

NamedTensors Sample() {
  NamedTensors t;
  t.emplace_back("a.weight", testing::Randn({2, 3, 4}, 1));
  t.emplace_back("b", testing::Randn({5}, 2, at::kDouble));
  t.emplace_back("steps", at::arange(7, at::TensorOptions().dtype(at::kLong)));
  t.emplace_back("scalar", at::full({}, 3.5, at::TensorOptions().dtype(at::kFloat)));
  return t;
}

TEST(TensorFileTest, RoundTripKeepsNamesOrderDtypesAndValues) {
  NamedTensors in = Sample();
  StatusOr<std::string> bytes = SerializeTensors(in);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  StatusOr<NamedTensors> out = ParseTensorFile(*bytes, "mem");
  ASSERT_TRUE(out.ok()) << out.status();
  ASSERT_EQ(out->size(), in.size());
  for (size_t i = 0; i < in.size(); ++i) {
    EXPECT_EQ((*out)[i].first, in[i].first);
    EXPECT_EQ((*out)[i].second.scalar_type(), in[i].second.scalar_type());
    EXPECT_TRUE((*out)[i].second.equal(in[i].second)) << in[i].first;
  }
  ASSERT_NE(FindTensor(*out, "steps"), nullptr);
  EXPECT_EQ(FindTensor(*out, "nope"), nullptr);
}

TEST(TensorFileTest, ExactByteLayoutOfOneTensor) {
  NamedTensors in;
  in.emplace_back("x", at::tensor({1.0f, -2.0f}));
  StatusOr<std::string> bytes = SerializeTensors(in);
  ASSERT_TRUE(bytes.ok());
  // magic 8 + count 4 + name len 4 + name 1 + dtype 1 + rank 1 + size 8 + data 8 + end 8
  ASSERT_EQ(bytes->size(), 43u);
  EXPECT_EQ(bytes->substr(0, 8), "NOCTNTF1");
  EXPECT_EQ(bytes->substr(35), "NTFEND01");
  EXPECT_EQ((*bytes)[17], 1);  // float32
  EXPECT_EQ((*bytes)[18], 1);  // rank
  float v[2];
  std::memcpy(v, bytes->data() + 27, 8);
  EXPECT_EQ(v[0], 1.0f);
  EXPECT_EQ(v[1], -2.0f);
}

TEST(TensorFileTest, EveryTruncationAndCorruptionIsRefused) {
  StatusOr<std::string> bytes = SerializeTensors(Sample());
  ASSERT_TRUE(bytes.ok());
  for (size_t n = 0; n < bytes->size(); ++n) {
    StatusOr<NamedTensors> r = ParseTensorFile(std::string_view(*bytes).substr(0, n), "cut");
    EXPECT_FALSE(r.ok()) << "prefix of " << n << " bytes accepted";
  }
  std::string bad = *bytes;
  bad[0] = 'X';
  EXPECT_EQ(ParseTensorFile(bad, "m").status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(ParseTensorFile(*bytes + "x", "m").status().code(), StatusCode::kDataLoss);
  bad = *bytes;
  bad[bad.size() - 1] = '9';
  EXPECT_EQ(ParseTensorFile(bad, "m").status().code(), StatusCode::kDataLoss);
}

TEST(TensorFileTest, RejectsDuplicateNamesAndUnsupportedDtypes) {
  NamedTensors dup;
  dup.emplace_back("a", at::zeros({1}));
  dup.emplace_back("a", at::zeros({1}));
  EXPECT_FALSE(SerializeTensors(dup).ok());
  NamedTensors half;
  half.emplace_back("h", at::zeros({2}, at::TensorOptions().dtype(at::kInt)));
  EXPECT_FALSE(SerializeTensors(half).ok());
}

TEST(TensorFileTest, WritesAtomicallyAndReadsBack) {
  const std::string path = ::testing::TempDir() + "/tensor_file_test.ntf";
  ASSERT_TRUE(WriteTensorFile(path, Sample()).ok());
  StatusOr<NamedTensors> r = ReadTensorFile(path);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->size(), 4u);
  EXPECT_FALSE(ReadTensorFile(path + ".missing").ok());
}

}  // namespace
}  // namespace noctua
