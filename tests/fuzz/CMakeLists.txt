# libFuzzer targets: tests/fuzz/fuzz_<name>.cpp, each with LLVMFuzzerTestOneInput over pure parsing
# code. They need clang, so the main build (any compiler) registers ctest tests that configure and
# build a clang sub-build (MOURA_FUZZERS_ONLY, under ASan and UBSan) and then run each fuzzer for
# MOURA_FUZZ_SECONDS. Any crash, leak or sanitizer report fails the test.
file(GLOB MOURA_FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cpp)

if(MOURA_FUZZERS_ONLY)
  # The configuration loader lives in service/, which this build does not make whole.
  add_library(moura_config_for_fuzzing STATIC ${PROJECT_SOURCE_DIR}/service/config.cpp)
  target_include_directories(moura_config_for_fuzzing PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(moura_config_for_fuzzing PUBLIC moura_intermagnet moura_fusion tomlplusplus::tomlplusplus fmt::fmt)
  foreach(src ${MOURA_FUZZ_SOURCES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_link_libraries(${name} PRIVATE moura_intermagnet moura_fusion moura_config_for_fuzzing)
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  endforeach()
  return()
endif()

find_program(MOURA_CLANGXX clang++)
find_program(MOURA_CLANG clang)
if(NOT MOURA_CLANGXX OR NOT MOURA_CLANG)
  message(WARNING "moura: clang not found (Debian package 'clang'): the fuzz tests are not registered")
  return()
endif()

set(fuzz_build ${PROJECT_BINARY_DIR}/fuzz)
add_test(NAME fuzz.build
         COMMAND ${CMAKE_COMMAND} -DSOURCE=${PROJECT_SOURCE_DIR} -DBUILD=${fuzz_build}
                 -DCC=${MOURA_CLANG} -DCXX=${MOURA_CLANGXX} -P ${CMAKE_CURRENT_SOURCE_DIR}/build_fuzzers.cmake)
# A high cost makes ctest start the sub-build first, beside the other tests, not after them.
set_tests_properties(fuzz.build PROPERTIES FIXTURES_SETUP moura_fuzzers LABELS fuzz TIMEOUT 900 COST 10000)

foreach(src ${MOURA_FUZZ_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  string(REPLACE "fuzz_" "" short ${name})
  set(corpus ${fuzz_build}/corpus/${short})
  set(seeds ${CMAKE_CURRENT_SOURCE_DIR}/seeds/${short})
  add_test(NAME fuzz.${short}
           COMMAND ${CMAKE_COMMAND} -DFUZZER=${fuzz_build}/tests/fuzz/${name} -DCORPUS=${corpus} -DSEEDS=${seeds}
                   -DSECONDS=${MOURA_FUZZ_SECONDS} -P ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.cmake)
  math(EXPR fuzz_timeout "${MOURA_FUZZ_SECONDS} + 120")
  set_tests_properties(fuzz.${short} PROPERTIES FIXTURES_REQUIRED moura_fuzzers LABELS fuzz
                       TIMEOUT ${fuzz_timeout} COST 5000)
endforeach()
