// Fields: the one description of an options struct that config files, --help text and
// `noctua config` all read.
//
// An options struct lists its fields once, with names, defaults (its member initialisers)
// and help text:
//
//   struct RansacOptions {
//     int iterations = 15;
//     void VisitFields(FieldVisitor& v) {
//       v.Field("iterations", iterations, "hypotheses drawn per problem");
//     }
//   };
//
// Readers (JSON), writers and documentation generators are FieldVisitors. Keeping the
// visitor virtual keeps the JSON library out of every header that declares options.
#ifndef NOCTUA_CORE_UTIL_FIELDS_H_
#define NOCTUA_CORE_UTIL_FIELDS_H_

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace noctua {

class FieldVisitor {
 public:
  virtual ~FieldVisitor() = default;
  virtual void Field(std::string_view name, bool& value, std::string_view help) = 0;
  virtual void Field(std::string_view name, int& value, std::string_view help) = 0;
  virtual void Field(std::string_view name, int64_t& value, std::string_view help) = 0;
  virtual void Field(std::string_view name, double& value, std::string_view help) = 0;
  virtual void Field(std::string_view name, std::string& value, std::string_view help) = 0;
  virtual void Field(std::string_view name, std::vector<double>& value,
                     std::string_view help) = 0;
  virtual void Field(std::string_view name, std::vector<int>& value,
                     std::string_view help) = 0;
  // A nested options struct; `visit` calls its VisitFields with the visitor it is given.
  virtual void Section(std::string_view name, std::string_view help,
                       const std::function<void(FieldVisitor&)>& visit) = 0;

  // Convenience for nested structs that have VisitFields(FieldVisitor&).
  template <typename T>
  void Nested(std::string_view name, T& section, std::string_view help) {
    Section(name, help, [&section](FieldVisitor& v) { section.VisitFields(v); });
  }
};

}  // namespace noctua

#endif  // NOCTUA_CORE_UTIL_FIELDS_H_
