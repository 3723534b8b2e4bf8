# moura_test_support_lib: what the tests and the benchmarks share, without gtest: child processes,
# whole files, the misbehaving HTTP server, the synthetic reference observatory. Header-only; a file
# that includes service/ headers (reference_server.hpp) is for targets that link moura_service.
add_library(moura_test_support_lib INTERFACE)
target_include_directories(moura_test_support_lib INTERFACE ${PROJECT_SOURCE_DIR}/tests ${PROJECT_SOURCE_DIR})
target_compile_definitions(moura_test_support_lib INTERFACE MOURA_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                                                            MOURA_BINARY_DIR="${PROJECT_BINARY_DIR}")
