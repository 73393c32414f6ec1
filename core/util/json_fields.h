// Reading and writing options structs (see fields.h) as JSON text.
//
// Reading is strict: an unknown key, a wrong type or an out-of-range integer is an
// INVALID_ARGUMENT that names the field by its dotted path ("ransac.iterations: expected an
// integer, got a string"). Fields absent from the text keep their current (default) values.
// On error the target is left unchanged: reading goes into a copy first.
#ifndef NOCTUA_CORE_UTIL_JSON_FIELDS_H_
#define NOCTUA_CORE_UTIL_JSON_FIELDS_H_

#include <functional>
#include <string>
#include <string_view>

#include "core/util/fields.h"
#include "core/util/status.h"

namespace noctua {

namespace internal {
// `visit` runs VisitFields of the target with the visitor given. `origin` names the source
// in error messages (a file path, "--set", ...).
Status ReadJsonFieldsImpl(std::string_view json_text, std::string_view origin,
                          const std::function<void(FieldVisitor&)>& visit);
std::string WriteJsonFieldsImpl(const std::function<void(FieldVisitor&)>& visit,
                                bool with_help);
}  // namespace internal

// Parses `json_text` into `*options` (a struct with VisitFields). Unchanged on error.
template <typename T>
Status ReadJsonFields(std::string_view json_text, std::string_view origin, T* options) {
  T copy = *options;
  Status s = internal::ReadJsonFieldsImpl(json_text, origin,
                                          [&copy](FieldVisitor& v) { copy.VisitFields(v); });
  if (s.ok()) *options = std::move(copy);
  return s;
}

// Pretty-printed JSON of every field; with_help adds a "//"-free sibling "_help" object per
// section so the output stays valid JSON and documents itself.
template <typename T>
std::string WriteJsonFields(const T& options, bool with_help = false) {
  T copy = options;  // visitors take non-const references
  return internal::WriteJsonFieldsImpl([&copy](FieldVisitor& v) { copy.VisitFields(v); },
                                       with_help);
}

// Turns "ransac.iterations=100" into the JSON text {"ransac": {"iterations": 100}}. The value
// is read as JSON when it parses as JSON (numbers, true/false, arrays, quoted strings) and as
// a plain string otherwise. INVALID_ARGUMENT when there is no '=' or the key is empty.
StatusOr<std::string> OverrideToJson(std::string_view assignment);

// Applies one "--set path=value" override to *options. Unchanged on error.
template <typename T>
Status ApplyOverride(std::string_view assignment, T* options) {
  StatusOr<std::string> text = OverrideToJson(assignment);
  if (!text.ok()) return text.status();
  return ReadJsonFields(*text, "--set " + std::string(assignment), options);
}

// One line per field, "path  default  help", for --help epilogues and docs/config.md.
template <typename T>
std::string DescribeFields(const T& options);

namespace internal {
std::string DescribeFieldsImpl(const std::function<void(FieldVisitor&)>& visit);
}  // namespace internal

template <typename T>
std::string DescribeFields(const T& options) {
  T copy = options;
  return internal::DescribeFieldsImpl([&copy](FieldVisitor& v) { copy.VisitFields(v); });
}

}  // namespace noctua

#endif  // NOCTUA_CORE_UTIL_JSON_FIELDS_H_
