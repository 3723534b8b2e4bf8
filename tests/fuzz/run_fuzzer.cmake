# cmake -DFUZZER=... -DCORPUS=dir -DSEEDS=dir -DSECONDS=60 -P run_fuzzer.cmake
# The fuzzer writes what it finds into CORPUS (in the build tree) and reads SEEDS (in the source tree).
file(MAKE_DIRECTORY ${CORPUS})
set(dirs ${CORPUS})
if(EXISTS ${SEEDS})
  list(APPEND dirs ${SEEDS})
endif()
set(ENV{ASAN_OPTIONS} "detect_leaks=1:abort_on_error=0:halt_on_error=1")
set(ENV{UBSAN_OPTIONS} "print_stacktrace=1:halt_on_error=1")
execute_process(COMMAND ${FUZZER} -max_total_time=${SECONDS} -timeout=10 -rss_limit_mb=2048 -max_len=16384
                        -print_final_stats=1 ${dirs}
                RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "${FUZZER}: a crash, leak or sanitizer report (exit ${rc}); the input is in the working directory")
endif()
