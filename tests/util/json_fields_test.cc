#include "core/util/json_fields.h"

#include <gtest/gtest.h>

namespace noctua {
namespace {

struct Inner {
  double gain = 1.5;
  std::vector<int> sizes = {9, 15};
  void VisitFields(FieldVisitor& v) {
    v.Field("gain", gain, "a gain");
    v.Field("sizes", sizes, "filter sizes");
  }
};

struct Outer {
  int count = 3;
  int64_t seed = 0;
  bool on = false;
  std::string name = "x";
  std::vector<double> values = {1, 2};
  Inner inner;
  void VisitFields(FieldVisitor& v) {
    v.Field("count", count, "how many");
    v.Field("seed", seed, "seed");
    v.Field("on", on, "switch");
    v.Field("name", name, "a name");
    v.Field("values", values, "numbers");
    v.Nested("inner", inner, "nested section");
  }
};

std::string ReadError(const std::string& text) {
  Outer o;
  Status s = ReadJsonFields(text, "cfg.json", &o);
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << text;
  return s.message();
}

TEST(JsonFieldsTest, ReadsSubsetOverDefaults) {
  Outer o;
  ASSERT_TRUE(ReadJsonFields(R"({"count": 7, "inner": {"gain": 2.5}, "on": true})", "t", &o).ok());
  EXPECT_EQ(o.count, 7);
  EXPECT_TRUE(o.on);
  EXPECT_EQ(o.inner.gain, 2.5);
  EXPECT_EQ(o.name, "x");                          // untouched default
  EXPECT_EQ(o.inner.sizes, (std::vector<int>{9, 15}));
}

TEST(JsonFieldsTest, ErrorsNameTheFieldAndLeaveTargetUnchanged) {
  EXPECT_EQ(ReadError(R"({"count": "seven"})"),
            "cfg.json: count: expected an integer, got a string");
  EXPECT_EQ(ReadError(R"({"inner": {"gain": [1]}})"),
            "cfg.json: inner.gain: expected a number, got an array");
  EXPECT_EQ(ReadError(R"({"inner": {"gian": 1}})"), "cfg.json: inner.gian: unknown field");
  EXPECT_EQ(ReadError(R"({"inner": {"sizes": [9, 1.5]}})"),
            "cfg.json: inner.sizes[1]: expected a 32-bit integer, got a number");
  EXPECT_EQ(ReadError(R"({"count": 1e12})"),
            "cfg.json: count: integer 1000000000000 out of range [-2147483648, 2147483647]");
  EXPECT_EQ(ReadError(R"({"on": 1})"), "cfg.json: on: expected a boolean, got an integer");
  EXPECT_EQ(ReadError(R"([1, 2])"),
            "cfg.json: expected a JSON object at the top level, got an array");
  EXPECT_NE(ReadError(R"({"count": 1,)").find("not valid JSON at byte"), std::string::npos);

  Outer o;
  o.count = 42;
  ASSERT_FALSE(ReadJsonFields(R"({"count": 1, "bogus": 2})", "t", &o).ok());
  EXPECT_EQ(o.count, 42);  // nothing applied on error
}

TEST(JsonFieldsTest, WriteThenReadRoundTrips) {
  Outer o;
  o.count = -4;
  o.seed = 1234567890123;
  o.values = {0.1, 1e-5, 3.0};
  o.inner.gain = 1.0 / 3.0;
  Outer back;
  ASSERT_TRUE(ReadJsonFields(WriteJsonFields(o), "t", &back).ok());
  EXPECT_EQ(back.count, -4);
  EXPECT_EQ(back.seed, 1234567890123);
  EXPECT_EQ(back.values, o.values);
  EXPECT_EQ(back.inner.gain, o.inner.gain);  // exact: shortest round-trip formatting
  // With help the output is still valid JSON, but "_help" is not a field: reading it back is
  // refused (the help form is documentation).
  EXPECT_NE(WriteJsonFields(o, true).find("\"_help\""), std::string::npos);
}

TEST(JsonFieldsTest, CommentsAreAllowed) {
  Outer o;
  ASSERT_TRUE(ReadJsonFields("{\n // the count\n \"count\": 2 }", "t", &o).ok());
  EXPECT_EQ(o.count, 2);
}

TEST(JsonFieldsTest, Overrides) {
  Outer o;
  ASSERT_TRUE(ApplyOverride("inner.gain=0.25", &o).ok());
  EXPECT_EQ(o.inner.gain, 0.25);
  ASSERT_TRUE(ApplyOverride("name=hello world", &o).ok());  // not JSON: taken as a string
  EXPECT_EQ(o.name, "hello world");
  ASSERT_TRUE(ApplyOverride("values=[4,5]", &o).ok());
  EXPECT_EQ(o.values, (std::vector<double>{4, 5}));
  Status s = ApplyOverride("inner.nope=1", &o);
  EXPECT_NE(s.message().find("inner.nope: unknown field"), std::string::npos) << s;
  EXPECT_FALSE(ApplyOverride("count", &o).ok());
  EXPECT_FALSE(ApplyOverride("a..b=1", &o).ok());
  EXPECT_FALSE(ApplyOverride("count=abc", &o).ok());  // a string where an integer goes
}

TEST(JsonFieldsTest, DescribeListsEveryField) {
  const std::string d = DescribeFields(Outer{});
  for (const char* f : {"count", "seed", "on", "name", "values", "inner.gain", "inner.sizes"}) {
    EXPECT_NE(d.find(f), std::string::npos) << f;
  }
  EXPECT_NE(d.find("filter sizes"), std::string::npos);
}

}  // namespace
}  // namespace noctua
