if(NOT TARGET benchmark::benchmark)
  return()  # Google Benchmark absent (e.g. the GPU machine's build): skip these
endif()
noctua_add_bench(synth_bench SOURCES synth_bench.cc
                 LIBS noctua_synth noctua_data benchmark::benchmark)

# The night-hardness table of docs/synth.md without the full client (links only the renderer).
noctua_add_bench(synth_check SOURCES synth_check_main.cc
                 LIBS noctua_synth noctua_config CLI11::CLI11)
