# Benchmarks: timed commands and Google Benchmark programs. Speed goals are checked here, never in tests.
# moura_add_bench(<name> <source> LIBS <libraries...> [SPAWNS_MOURA]): a program in build/bench/;
# SPAWNS_MOURA when it runs build/moura as a user would (it is then built first).
function(moura_add_bench name source)
  cmake_parse_arguments(B "SPAWNS_MOURA" "" "LIBS" ${ARGN})
  add_executable(${name} ${source})
  target_link_libraries(${name} PRIVATE ${B_LIBS})
  target_compile_definitions(${name} PRIVATE MOURA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                             MOURA_BINARY_DIR="${PROJECT_BINARY_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
  if(B_SPAWNS_MOURA)
    add_dependencies(${name} moura)
  endif()
  if(MOURA_SANITIZE)
    # A benchmark under ASan measures the sanitizers, and no test runs one: in the sanitized build (CI's)
    # they are compiled only to prove that they compile and link, at -O0 -g0 without the sanitizers'
    # instrumentation (less than half the compile time; linked, as everything there, with their runtimes).
    # Run them from a plain build.
    target_compile_options(${name} PRIVATE -O0 -g0 -fno-sanitize=all)
  endif()
endfunction()

# IAGA-2002 (issue 2): a year of one-minute data into X Y Z F, against `wc -l`; and (issue 17) `moura iaga
# info` and `dump` on the year as 365 day files and as one file, against `wc -l` on the same files.
moura_add_bench(bench_iaga_read iaga_read_bench.cpp LIBS moura_intermagnet SPAWNS_MOURA)
# The instrument model (issue 3): calibration arithmetic, read+parse, `moura calibrate`, in one run.
moura_add_bench(bench_instrument instrument_bench.cpp LIBS moura_config moura_common SPAWNS_MOURA)
# The comparison stages after calibration (issue 4): minute filter and per-minute estimators, 90 days at 1 Hz.
moura_add_bench(bench_comparison comparison_bench.cpp LIBS moura_fusion)
# `moura compare` (issue 4) over generated 30- and 90-day campaigns: wall time and max RSS of the command,
# and, in the same run, read+parse against the fusion stages after calibration.
moura_add_bench(bench_compare compare_bench.cpp LIBS moura_config moura_common moura_test_support_lib SPAWNS_MOURA)
# The live service: `moura serve` end to end (TCP input → CalibratedSample on DDS) at 10 Hz and 1 kHz beside
# ddsperf in the same run, its CPU at 10 Hz, and its resident memory through a simulated week.
moura_add_bench(bench_serve serve_bench.cpp LIBS moura_service moura_test_support_lib SPAWNS_MOURA)
# Geomagnetic activity (issue 14): `moura storms` scored per year against SYM-H and Ebro's SC list
# (ESK hourly means, ../shared/data/activity; SYM-H decompressed by the bzip2 command at run time), and its
# sudden commencements on a minute development series (activity_dev_series.hpp).
moura_add_bench(bench_activity_score activity_score.cpp LIBS moura_fusion moura_intermagnet nlohmann_json::nlohmann_json
                SPAWNS_MOURA)
# A year of minutes through the storm detector and the K index (issue 14), against parsing the same year,
# and `moura storms --kindex` on it, in one run.
moura_add_bench(bench_kindex kindex_bench.cpp LIBS moura_fusion moura_intermagnet SPAWNS_MOURA)
# Many stations on one host (issue 13): a hundred `moura serve` and two monitors (discovery, seq, CPU and
# VmRSS of each), and a soak of one service (file descriptors, threads, VmRSS per simulated day).
moura_add_bench(bench_serve_many serve_many_bench.cpp LIBS moura_service moura_test_support_lib SPAWNS_MOURA)
# The HAPI server (issue 17): `moura hapi` over a month of minutes: rows/s served, the latency of a one-day
# request, and the server's memory with ten concurrent clients, in one run.
moura_add_bench(bench_hapi hapi_bench.cpp LIBS moura_hapi moura_test_support_lib SPAWNS_MOURA)
# Raw frames at the speed of the disk (issue 15): on one generated file, `wc -l`, read + parse + CRC (one
# thread and one per core), `moura calibrate` and `moura compare`, best of N, and their ratios to `wc -l`.
moura_add_bench(bench_raw_frames raw_frames_bench.cpp LIBS moura_config moura_common moura_test_support_lib
                SPAWNS_MOURA)
# Reprocessing (issue 15, docs/reprocess.md): one station × two months of a 1 Hz journal, one pass against
# the two month runs in separate processes, and the stores compared.
moura_add_bench(bench_reprocess reprocess_bench.cpp LIBS moura_service moura_test_support_lib SPAWNS_MOURA)
