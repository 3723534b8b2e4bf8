# Benchmarks: timed commands and Google Benchmark programs. Speed goals are checked here, never in tests.
add_executable(bench_iaga_read iaga_read_bench.cpp)
target_link_libraries(bench_iaga_read PRIVATE moura_intermagnet)
set_target_properties(bench_iaga_read PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
