# Benchmarks: timed commands and Google Benchmark programs. Speed goals are checked here, never in tests.
add_executable(bench_iaga_read iaga_read_bench.cpp)
target_link_libraries(bench_iaga_read PRIVATE moura_intermagnet)
set_target_properties(bench_iaga_read PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

# The instrument model (issue 3): calibration arithmetic, read+parse, `moura calibrate`, in one run.
add_executable(bench_instrument instrument_bench.cpp)
target_link_libraries(bench_instrument PRIVATE moura_service)
target_compile_definitions(bench_instrument PRIVATE MOURA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                    MOURA_BINARY_DIR="${PROJECT_BINARY_DIR}")
set_target_properties(bench_instrument PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
add_dependencies(bench_instrument moura)

# The comparison stages after calibration (issue 4): minute filter and per-minute estimators, 90 days at 1 Hz.
add_executable(bench_comparison comparison_bench.cpp)
target_link_libraries(bench_comparison PRIVATE moura_fusion)
set_target_properties(bench_comparison PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)

# `moura compare` (issue 4) over generated 30- and 90-day campaigns: wall time and max RSS of the command,
# and, in the same run, read+parse against the fusion stages after calibration.
add_executable(bench_compare compare_bench.cpp)
target_link_libraries(bench_compare PRIVATE moura_service)
target_compile_definitions(bench_compare PRIVATE MOURA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                 MOURA_BINARY_DIR="${PROJECT_BINARY_DIR}")
set_target_properties(bench_compare PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
add_dependencies(bench_compare moura)
