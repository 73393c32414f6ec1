// Shared set-up of the renderer tests: a tiny world (few runs, few frames, 128 x 96) and a
// scratch directory.
#ifndef NOCTUA_TESTS_SYNTH_SYNTH_TEST_UTIL_H_
#define NOCTUA_TESTS_SYNTH_SYNTH_TEST_UTIL_H_

#include <memory>
#include <string>

#include "core/data/synth/synthesizer.h"

namespace noctua::synth {

// Runs: 0 teach (11:00), 1 at 12:00 (day), 2 at 01:00 after midnight (night) unless runs > 3.
SynthOptions TinyOptions(int runs = 3, int frames = 12, int64_t seed = 7);
std::unique_ptr<Synthesizer> MakeSynth(const SynthOptions& options);
// A fresh empty directory under the test temp dir.
std::string ScratchDir(const std::string& name);

}  // namespace noctua::synth

#endif  // NOCTUA_TESTS_SYNTH_SYNTH_TEST_UTIL_H_
