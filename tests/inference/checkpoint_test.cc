#include "core/inference/checkpoint.h"

#include <unistd.h>

#include <ATen/ATen.h>
#include <gtest/gtest.h>

#include "core/util/files.h"

namespace noctua {
namespace {

Checkpoint Sample() {
  at::manual_seed(3);
  Checkpoint ck;
  ck.meta.method = "joint";
  ck.meta.epoch = 4;
  ck.meta.step = 1234;
  ck.meta.config_json = R"({"train": {"epochs": 5}})";
  ck.meta.manifest_hash = "abc123";
  ck.meta.rng_state = std::string("\x01\x00\xff", 3);
  ck.tensors["a.weight"] = at::randn({3, 4, 5});
  ck.tensors["a.bias"] = at::randn({7}, at::kDouble);
  ck.tensors["b.count"] = at::arange(10, at::kLong);
  ck.tensors["c.half"] = at::randn({2, 3}).to(at::kBFloat16);
  ck.tensors["d.scalar"] = at::scalar_tensor(2.5);
  ck.tensors["e.strided"] = at::randn({4, 6}).t();  // non-contiguous on the way in
  return ck;
}

std::string Path(const std::string& name) {
  return ::testing::TempDir() + "/noctua_ck_" + std::to_string(::getpid()) + "_" + name;
}

TEST(CheckpointTest, RoundTripIsBitIdentical) {
  const Checkpoint ck = Sample();
  ASSERT_TRUE(WriteCheckpoint(Path("rt"), ck).ok());
  StatusOr<Checkpoint> back = ReadCheckpoint(Path("rt"));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->meta.method, "joint");
  EXPECT_EQ(back->meta.epoch, 4);
  EXPECT_EQ(back->meta.step, 1234);
  EXPECT_EQ(back->meta.config_json, ck.meta.config_json);
  EXPECT_EQ(back->meta.manifest_hash, "abc123");
  EXPECT_EQ(back->meta.rng_state, ck.meta.rng_state);
  ASSERT_EQ(back->tensors.size(), ck.tensors.size());
  for (const auto& [name, t] : ck.tensors) {
    const at::Tensor& r = back->tensors.at(name);
    EXPECT_EQ(r.scalar_type(), t.scalar_type()) << name;
    EXPECT_EQ(r.sizes(), t.sizes()) << name;
    EXPECT_TRUE(at::equal(r, t.contiguous())) << name;  // exact, not approximate
  }
}

TEST(CheckpointTest, EveryTruncationIsRefusedAsDataLoss) {
  Status s;
  const std::string bytes = SerializeCheckpoint(Sample(), &s);
  ASSERT_TRUE(s.ok());
  for (size_t cut = 0; cut < bytes.size(); cut += 1 + bytes.size() / 97) {
    StatusOr<Checkpoint> r = ParseCheckpoint(bytes.substr(0, cut), "x.ckpt");
    ASSERT_FALSE(r.ok()) << "cut at " << cut;
    EXPECT_TRUE(r.status().code() == StatusCode::kDataLoss ||
                r.status().code() == StatusCode::kInvalidArgument)
        << r.status();
  }
  // A file cut inside the tensor data says how much is missing.
  ASSERT_TRUE(WriteFileAtomic(Path("trunc"), bytes.substr(0, bytes.size() - 100)).ok());
  StatusOr<Checkpoint> r = ReadCheckpoint(Path("trunc"));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(r.status().message().find("truncated"), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find("100 missing"), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find(Path("trunc")), std::string::npos);
}

TEST(CheckpointTest, CorruptionAndForeignFilesAreRefused) {
  Status s;
  std::string bytes = SerializeCheckpoint(Sample(), &s);
  std::string flipped = bytes;
  flipped[flipped.size() - 20] ^= 0x40;  // inside the last tensor's data
  StatusOr<Checkpoint> r = ParseCheckpoint(flipped, "x");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kDataLoss);
  EXPECT_NE(r.status().message().find("checksum"), std::string::npos);

  r = ParseCheckpoint("PK\x03\x04 this is a zip file, not a checkpoint", "model.pt");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("not a Noctua checkpoint"), std::string::npos);

  std::string future = bytes;
  future[8] = 9;  // format version 9
  r = ParseCheckpoint(future, "x");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().message().find("format version 9"), std::string::npos);

  EXPECT_EQ(ReadCheckpoint(Path("missing")).status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(WriteFileAtomic(Path("extra"), bytes + "junk").ok());
  EXPECT_EQ(ReadCheckpoint(Path("extra")).status().code(), StatusCode::kDataLoss);
}

}  // namespace
}  // namespace noctua
