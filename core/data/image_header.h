// Width and height of an encoded image read from its header, without decoding: a request that
// claims a huge image in a small file is refused before anything is allocated. PNG: the IHDR
// chunk; JPEG: the first frame header (SOFn), skipping the segments before it.
// Thread-safety: pure functions.
#ifndef NOCTUA_CORE_DATA_IMAGE_HEADER_H_
#define NOCTUA_CORE_DATA_IMAGE_HEADER_H_

#include <string_view>

#include "core/util/status.h"

namespace noctua {

struct ImageHeaderSize {
  int width = 0;
  int height = 0;
};

// INVALID_ARGUMENT for data that is neither PNG nor JPEG, a header cut short or corrupt, and
// JPEGs whose height comes later in a DNL segment (libjpeg does not support them). Sizes above
// INT_MAX read as INT_MAX (the callers' limits refuse them).
StatusOr<ImageHeaderSize> PeekImageSize(std::string_view bytes);

}  // namespace noctua

#endif  // NOCTUA_CORE_DATA_IMAGE_HEADER_H_
