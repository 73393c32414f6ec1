#include "tests/synth/synth_test_util.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>

namespace noctua::synth {

SynthOptions TinyOptions(int runs, int frames, int64_t seed) {
  SynthOptions o;
  o.runs = runs;
  o.frames = frames;
  o.width = 128;
  o.height = 96;
  o.seed = seed;
  o.threads = 2;
  o.route.extension = 80;
  o.world.texture_max_size = 256;
  // Run 1 at noon, run 2 at 01:00 the next night.
  o.schedule.first_repeat_hour = 12.0;
  o.schedule.repeat_interval_hours = 13.0;
  return o;
}

std::unique_ptr<Synthesizer> MakeSynth(const SynthOptions& options) {
  StatusOr<std::unique_ptr<Synthesizer>> s = Synthesizer::Create(options, CameraOptions());
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? std::move(s).value() : nullptr;
}

std::string ScratchDir(const std::string& name) {
  const char* tmp = std::getenv("TEST_TMPDIR");
  std::filesystem::path p = std::filesystem::path(tmp ? tmp : "/tmp") /
                            ("noctua_synth_" + name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p.string();
}

}  // namespace noctua::synth
