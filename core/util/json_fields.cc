#include "core/util/json_fields.h"

#include <cmath>
#include <limits>
#include <set>
#include <sstream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

namespace noctua {
namespace {

using nlohmann::json;

std::string Join(const std::string& prefix, std::string_view name) {
  return prefix.empty() ? std::string(name) : prefix + "." + std::string(name);
}

const char* TypeName(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned: return "an integer";
    case json::value_t::number_float: return "a number";
    case json::value_t::string: return "a string";
    case json::value_t::array: return "an array";
    case json::value_t::object: return "an object";
    default: return "an unsupported value";
  }
}

// Reads fields out of one JSON object, remembering which keys it used so that leftovers can
// be reported as unknown fields.
class JsonReader final : public FieldVisitor {
 public:
  JsonReader(const json& object, std::string path, std::string origin)
      : object_(object), path_(std::move(path)), origin_(std::move(origin)) {}

  Status Finish() {
    if (!status_.ok()) return status_;
    for (auto it = object_.begin(); it != object_.end(); ++it) {
      if (!used_.count(it.key())) {
        return Error(Join(path_, it.key()), "unknown field");
      }
    }
    return Status::Ok();
  }

  void Field(std::string_view name, bool& value, std::string_view) override {
    const json* j = Find(name);
    if (!j) return;
    if (!j->is_boolean()) return TypeError(name, "a boolean", *j);
    value = j->get<bool>();
  }
  void Field(std::string_view name, int& value, std::string_view) override {
    int64_t wide = value;
    if (ReadInteger(name, &wide, std::numeric_limits<int>::min(),
                    std::numeric_limits<int>::max())) {
      value = static_cast<int>(wide);
    }
  }
  void Field(std::string_view name, int64_t& value, std::string_view) override {
    ReadInteger(name, &value, std::numeric_limits<int64_t>::min(),
                std::numeric_limits<int64_t>::max());
  }
  void Field(std::string_view name, double& value, std::string_view) override {
    const json* j = Find(name);
    if (!j) return;
    if (!j->is_number()) return TypeError(name, "a number", *j);
    value = j->get<double>();
  }
  void Field(std::string_view name, std::string& value, std::string_view) override {
    const json* j = Find(name);
    if (!j) return;
    if (!j->is_string()) return TypeError(name, "a string", *j);
    value = j->get<std::string>();
  }
  void Field(std::string_view name, std::vector<double>& value, std::string_view) override {
    const json* j = Find(name);
    if (!j) return;
    if (!j->is_array()) return TypeError(name, "an array of numbers", *j);
    std::vector<double> out;
    for (size_t i = 0; i < j->size(); ++i) {
      if (!(*j)[i].is_number()) {
        return Fail(Error(fmt::format("{}[{}]", Join(path_, name), i),
                          fmt::format("expected a number, got {}", TypeName((*j)[i]))));
      }
      out.push_back((*j)[i].get<double>());
    }
    value = std::move(out);
  }
  void Field(std::string_view name, std::vector<int>& value, std::string_view) override {
    const json* j = Find(name);
    if (!j) return;
    if (!j->is_array()) return TypeError(name, "an array of integers", *j);
    std::vector<int> out;
    for (size_t i = 0; i < j->size(); ++i) {
      const json& e = (*j)[i];
      if (!e.is_number_integer() ||
          e.get<int64_t>() < std::numeric_limits<int>::min() ||
          e.get<int64_t>() > std::numeric_limits<int>::max()) {
        return Fail(Error(fmt::format("{}[{}]", Join(path_, name), i),
                          fmt::format("expected a 32-bit integer, got {}", TypeName(e))));
      }
      out.push_back(e.get<int>());
    }
    value = std::move(out);
  }
  void Section(std::string_view name, std::string_view,
               const std::function<void(FieldVisitor&)>& visit) override {
    const json* j = Find(name);
    if (!j) return;
    if (!j->is_object()) return TypeError(name, "an object", *j);
    JsonReader nested(*j, Join(path_, name), origin_);
    visit(nested);
    Fail(nested.Finish());
  }

 private:
  const json* Find(std::string_view name) {
    if (!status_.ok()) return nullptr;
    std::string key(name);
    auto it = object_.find(key);
    if (it == object_.end()) return nullptr;
    used_.insert(key);
    return &*it;
  }
  bool ReadInteger(std::string_view name, int64_t* value, int64_t lo, int64_t hi) {
    const json* j = Find(name);
    if (!j) return false;
    int64_t v = 0;
    if (j->is_number_integer()) {
      if (j->is_number_unsigned() &&
          j->get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
        Fail(Error(Join(path_, name), "integer out of range"));
        return false;
      }
      v = j->get<int64_t>();
    } else if (j->is_number_float() && std::isfinite(j->get<double>()) &&
               std::floor(j->get<double>()) == j->get<double>() &&
               std::fabs(j->get<double>()) < 9.0e15) {
      v = static_cast<int64_t>(j->get<double>());  // 1e3 written for 1000
    } else {
      TypeError(name, "an integer", *j);
      return false;
    }
    if (v < lo || v > hi) {
      Fail(Error(Join(path_, name), fmt::format("integer {} out of range [{}, {}]", v, lo, hi)));
      return false;
    }
    *value = v;
    return true;
  }
  void TypeError(std::string_view name, const char* expected, const json& got) {
    Fail(Error(Join(path_, name), fmt::format("expected {}, got {}", expected, TypeName(got))));
  }
  Status Error(const std::string& field, const std::string& what) const {
    return InvalidArgumentError(
        origin_.empty() ? fmt::format("{}: {}", field, what)
                        : fmt::format("{}: {}: {}", origin_, field, what));
  }
  void Fail(Status s) {
    if (status_.ok() && !s.ok()) status_ = std::move(s);
  }

  const json& object_;
  std::string path_;
  std::string origin_;
  std::set<std::string> used_;
  Status status_;
};

class JsonWriter final : public FieldVisitor {
 public:
  explicit JsonWriter(bool with_help) : with_help_(with_help) {}
  json Take() {
    if (with_help_ && !help_.empty()) out_["_help"] = help_;
    return std::move(out_);
  }

  void Field(std::string_view n, bool& v, std::string_view h) override { Put(n, json(v), h); }
  void Field(std::string_view n, int& v, std::string_view h) override { Put(n, json(v), h); }
  void Field(std::string_view n, int64_t& v, std::string_view h) override { Put(n, json(v), h); }
  void Field(std::string_view n, double& v, std::string_view h) override { Put(n, json(v), h); }
  void Field(std::string_view n, std::string& v, std::string_view h) override {
    Put(n, json(v), h);
  }
  void Field(std::string_view n, std::vector<double>& v, std::string_view h) override {
    Put(n, json(v), h);
  }
  void Field(std::string_view n, std::vector<int>& v, std::string_view h) override {
    Put(n, json(v), h);
  }
  void Section(std::string_view n, std::string_view h,
               const std::function<void(FieldVisitor&)>& visit) override {
    JsonWriter nested(with_help_);
    visit(nested);
    Put(n, nested.Take(), h);
  }

 private:
  void Put(std::string_view name, json value, std::string_view help) {
    out_[std::string(name)] = std::move(value);
    if (with_help_) help_[std::string(name)] = std::string(help);
  }
  bool with_help_;
  json out_ = json::object();
  json help_ = json::object();
};

class Describer final : public FieldVisitor {
 public:
  std::string Take() { return out_.str(); }
  void Field(std::string_view n, bool& v, std::string_view h) override {
    Line(n, v ? "true" : "false", h);
  }
  void Field(std::string_view n, int& v, std::string_view h) override {
    Line(n, std::to_string(v), h);
  }
  void Field(std::string_view n, int64_t& v, std::string_view h) override {
    Line(n, std::to_string(v), h);
  }
  void Field(std::string_view n, double& v, std::string_view h) override {
    Line(n, json(v).dump(), h);
  }
  void Field(std::string_view n, std::string& v, std::string_view h) override {
    Line(n, json(v).dump(), h);
  }
  void Field(std::string_view n, std::vector<double>& v, std::string_view h) override {
    Line(n, json(v).dump(), h);
  }
  void Field(std::string_view n, std::vector<int>& v, std::string_view h) override {
    Line(n, json(v).dump(), h);
  }
  void Section(std::string_view n, std::string_view,
               const std::function<void(FieldVisitor&)>& visit) override {
    std::string saved = prefix_;
    prefix_ = Join(prefix_, n);
    visit(*this);
    prefix_ = saved;
  }

 private:
  void Line(std::string_view name, const std::string& value, std::string_view help) {
    out_ << fmt::format("  {:<34} {:<14} {}\n", Join(prefix_, name), value, help);
  }
  std::string prefix_;
  std::ostringstream out_;
};

}  // namespace

StatusOr<std::string> OverrideToJson(std::string_view assignment) {
  size_t eq = assignment.find('=');
  if (eq == std::string_view::npos) {
    return InvalidArgumentError(
        fmt::format("override '{}': expected path=value", assignment));
  }
  std::string_view key = assignment.substr(0, eq);
  std::string_view text = assignment.substr(eq + 1);
  if (key.empty() || key.front() == '.' || key.back() == '.' ||
      key.find("..") != std::string_view::npos) {
    return InvalidArgumentError(
        fmt::format("override '{}': the path must be dotted field names", assignment));
  }
  json value = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (value.is_discarded()) value = std::string(text);
  // Build the nesting from the innermost key outwards.
  std::vector<std::string> parts;
  size_t start = 0;
  while (true) {
    size_t dot = key.find('.', start);
    parts.emplace_back(key.substr(start, dot == std::string_view::npos ? dot : dot - start));
    if (dot == std::string_view::npos) break;
    start = dot + 1;
  }
  json out = std::move(value);
  for (auto it = parts.rbegin(); it != parts.rend(); ++it) {
    json wrapped = json::object();
    wrapped[*it] = std::move(out);
    out = std::move(wrapped);
  }
  return out.dump();
}

namespace internal {

Status ReadJsonFieldsImpl(std::string_view json_text, std::string_view origin,
                          const std::function<void(FieldVisitor&)>& visit) {
  json parsed = json::parse(json_text.begin(), json_text.end(), /*cb=*/nullptr,
                            /*allow_exceptions=*/false, /*ignore_comments=*/true);
  if (parsed.is_discarded()) {
    // Re-parse with exceptions only to recover nlohmann's byte position for the message.
    std::string where;
    try {
      json again = json::parse(json_text.begin(), json_text.end(), nullptr, true, true);
      (void)again;
    } catch (const json::parse_error& e) {
      where = fmt::format(" at byte {}", e.byte);
    }
    return InvalidArgumentError(fmt::format("{}: not valid JSON{}", origin, where));
  }
  if (!parsed.is_object()) {
    return InvalidArgumentError(
        fmt::format("{}: expected a JSON object at the top level, got {}", origin,
                    TypeName(parsed)));
  }
  JsonReader reader(parsed, "", std::string(origin));
  visit(reader);
  return reader.Finish();
}

std::string WriteJsonFieldsImpl(const std::function<void(FieldVisitor&)>& visit,
                                bool with_help) {
  JsonWriter writer(with_help);
  visit(writer);
  return writer.Take().dump(2) + "\n";
}

std::string DescribeFieldsImpl(const std::function<void(FieldVisitor&)>& visit) {
  Describer d;
  visit(d);
  return d.Take();
}

}  // namespace internal
}  // namespace noctua
