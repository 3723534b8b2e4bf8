# Tests mirror the source tree: tests/<layer>/<name>_test.cpp, one executable each, found by glob,
# linked to the layer they test. Real observatory data come from ../shared/data (MOURA_SHARED_DIR);
# a test that needs them says that it skipped when they are absent.
include(GoogleTest)

set(MOURA_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "The shared folder with data/ and reference/")

# moura_add_test_dir(<dir> <label> <libraries...>)
# A file whose name is in MOURA_TEST_LABEL_<name> (e.g. MOURA_TEST_LABEL_fault_test) gets that label
# instead, the TIMEOUT in MOURA_TEST_TIMEOUT_<name> (seconds) when set, and RUN_SERIAL when
# MOURA_TEST_SERIAL_<name> is true: `ctest -L fault` picks it.
function(moura_add_test_dir dir label)
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*_test.cpp)
  foreach(src ${sources})
    get_filename_component(name ${src} NAME_WE)
    set(target ${dir}_${name})
    set(test_label ${label})
    if(DEFINED MOURA_TEST_LABEL_${name})
      set(test_label ${MOURA_TEST_LABEL_${name}})
    endif()
    set(extra)
    if(DEFINED MOURA_TEST_TIMEOUT_${name})
      set(extra TIMEOUT ${MOURA_TEST_TIMEOUT_${name}})
    endif()
    if(MOURA_TEST_SERIAL_${name})
      list(APPEND extra RUN_SERIAL TRUE)
    endif()
    # Only the service's tests start `moura` ($MOURA_BINARY). The generator expression makes a target
    # depend on `moura`, so it is not given to the others: their programs compile beside the service's
    # libraries instead of waiting for the whole service to be linked.
    if(dir STREQUAL "service")
      list(APPEND extra ENVIRONMENT "MOURA_BINARY=$<TARGET_FILE:moura>")
    endif()
    add_executable(${target} ${src})
    if(MOURA_SANITIZE AND dir STREQUAL "service" AND NOT name IN_LIST MOURA_SANITIZED_O1_TESTS)
      # The service's test programs run `moura` (-O1, as the libraries) and read what it wrote: their own
      # code is gtest's and the test's, and at -O0 it compiles in about 40 % less CPU under the sanitizers
      # (docs/benchmarks.md, CI time), still instrumented. Those in MOURA_SANITIZED_O1_TESTS keep -O1.
      target_compile_options(${target} PRIVATE -O0)
    endif()
    set_property(GLOBAL APPEND PROPERTY MOURA_GTEST_TARGETS ${target})
    target_link_libraries(${target} PRIVATE ${ARGN} GTest::gtest GTest::gtest_main moura_test_support)
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60
                         PROPERTIES LABELS "${test_label}" ${extra})
  endforeach()
endfunction()

add_library(moura_test_support INTERFACE)
# The gtest side of the helpers (test_support.hpp); what bench/ shares with the tests is
# moura_test_support_lib (tests/support/).
target_link_libraries(moura_test_support INTERFACE moura_test_support_lib)
target_compile_definitions(moura_test_support INTERFACE
  MOURA_SHARED_DIR="${MOURA_SHARED_DIR}"
  MOURA_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
if(MOURA_SANITIZE)
  # Tests whose pace is a measure of speed take it down a notch under ASan (docs/reliability.md).
  target_compile_definitions(moura_test_support INTERFACE MOURA_SANITIZED=1)
endif()

# The offline tools linked to moura_tools alone: a tool that came to call the store, DDS, systemd or libcurl
# fails this link (the configure check in service/CMakeLists.txt sees only the declared links), and
# the test runs one of them.
add_executable(moura_tools_alone tools_alone.cpp)
target_link_libraries(moura_tools_alone PRIVATE moura_tools)
add_test(NAME tools.alone COMMAND moura_tools_alone iaga --help)
set_tests_properties(tools.alone PROPERTIES LABELS unit PASS_REGULAR_EXPRESSION "iaga")

moura_add_test_dir(core unit moura_core)
# The client over real TLS (tests/support/https_server.hpp, cpp-httplib): `ctest -L security`.
set(MOURA_TEST_LABEL_tls_test security)
moura_add_test_dir(intermagnet unit moura_intermagnet)
target_link_libraries(intermagnet_tls_test PRIVATE PkgConfig::HTTPLIB ZLIB::ZLIB)
moura_add_test_dir(fusion unit moura_fusion moura_intermagnet)
# The service under faults (kill -9, a full disk, a locked store, …) and under load: labels of their own.
set(MOURA_TEST_LABEL_fault_test fault)
set(MOURA_TEST_TIMEOUT_fault_test 240)
set(MOURA_TEST_LABEL_store_fault_test fault)
set(MOURA_TEST_TIMEOUT_store_fault_test 120)
set(MOURA_TEST_LABEL_restart_fault_test fault)
set(MOURA_TEST_TIMEOUT_restart_fault_test 240)
set(MOURA_TEST_LABEL_clock_step_fault_test fault)
set(MOURA_TEST_TIMEOUT_clock_step_fault_test 120)
set(MOURA_TEST_LABEL_load_test load)
set(MOURA_TEST_TIMEOUT_load_test 300)
# A network's reprocessing through deploy/reprocess/ under GNU parallel and a one-node Slurm of its own.
# Not RUN_SERIAL: it asserts that the stores and reports equal the single passes, byte for byte, and
# only prints its times; beside another test it takes longer (55 s alone under the sanitizers, against
# its jobs' 120 s and this 300 s). Its Slurm's ports are its own (reprocess_scheduler_test.cpp).
set(MOURA_TEST_LABEL_reprocess_scheduler_test load)
set(MOURA_TEST_TIMEOUT_reprocess_scheduler_test 300)
if(MOURA_SANITIZE)
  # Under the sanitizers the service has less headroom at the load tests' pace (25x): they run alone,
  # not beside a fuzzer or another service, so that their latency figures are the service's own.
  set(MOURA_TEST_SERIAL_load_test TRUE)
endif()
# Under the sanitizers, the service's tests whose own code must keep pace with `moura` (DDS readers and
# the serve fixtures of serve_support.hpp in the test program) keep -O1; the others compile at -O0.
set(MOURA_SANITIZED_O1_TESTS clock_step_fault_test dds_security_test dds_test fault_test load_test
                             reprocess_test restart_fault_test serve_test stations_test)
moura_add_test_dir(service integration moura_service)
# The power-cut shim (tests/support/powercut.c), LD_PRELOADed into `moura` by fault_test. Built without
# the sanitizers' flags: it is preloaded before ASan's runtime (ASAN_OPTIONS=verify_asan_link_order=0),
# and its calls go on to ASan's interceptors and the C library.
add_library(moura_powercut MODULE support/powercut.c)
set_target_properties(moura_powercut PROPERTIES COMPILE_OPTIONS "-O2;-Wall;-Wextra" LINK_OPTIONS "" PREFIX "")
target_link_libraries(moura_powercut PRIVATE ${CMAKE_DL_LIBS} -pthread)
add_dependencies(service_fault_test moura_powercut)
target_compile_definitions(service_fault_test PRIVATE MOURA_POWERCUT_SHIM="$<TARGET_FILE:moura_powercut>")
# The DDS Security tests (an openssl PKI, secure participants) also answer to `ctest -L security`.
# Their names are known only once gtest has listed them, so the label is added by a file ctest
# includes after the discovered tests.
file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/security_labels.cmake
     "foreach(t IN LISTS service_dds_security_test_TESTS)\n"
     "  set_tests_properties(\"\${t}\" PROPERTIES LABELS \"integration;security\")\n"
     "endforeach()\n")
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/security_labels.cmake)

# Under MOURA_SANITIZE every test, and every `moura` process it starts, writes its ASan, LeakSanitizer
# and UBSan reports to a file of its own in build/sanitizer-reports/ (log_path, named by executable and
# pid). A report still fails the process that meets it, but a child that a test kills, or whose exit
# status it does not read, could have had one in a stderr nobody looks at: the last test,
# sanitizers.reports, fails if any report was written during the run, and prints them all.
if(MOURA_SANITIZE)
  set(reports ${PROJECT_BINARY_DIR}/sanitizer-reports)
  set(MOURA_SANITIZER_ENV "ASAN_OPTIONS=log_path=${reports}/asan:log_exe_name=1"
                          "UBSAN_OPTIONS=print_stacktrace=1:log_path=${reports}/ubsan:log_exe_name=1")
  add_test(NAME sanitizers.clear COMMAND ${CMAKE_COMMAND} -DDIR=${reports} -DMODE=clear
                                         -P ${CMAKE_CURRENT_SOURCE_DIR}/sanitizer_reports.cmake)
  add_test(NAME sanitizers.reports COMMAND ${CMAKE_COMMAND} -DDIR=${reports} -DMODE=check
                                           -P ${CMAKE_CURRENT_SOURCE_DIR}/sanitizer_reports.cmake)
  set_tests_properties(sanitizers.clear PROPERTIES FIXTURES_SETUP moura_sanitizer_reports LABELS unit)
  set_tests_properties(sanitizers.reports PROPERTIES FIXTURES_CLEANUP moura_sanitizer_reports LABELS unit)
  # The GoogleTest cases are known only once gtest has listed them: a file ctest includes after them
  # gives each the same environment (ctest adds it to the MOURA_BINARY that gtest_discover_tests set;
  # a list can't go through gtest_discover_tests' PROPERTIES) and fixture.
  get_property(targets GLOBAL PROPERTY MOURA_GTEST_TARGETS)
  set(body "")
  foreach(target ${targets})
    string(APPEND body "foreach(t IN LISTS ${target}_TESTS)\n"
                       "  set_tests_properties(\"\${t}\" PROPERTIES ENVIRONMENT \"${MOURA_SANITIZER_ENV}\"\n"
                       "                       FIXTURES_REQUIRED moura_sanitizer_reports)\n"
                       "endforeach()\n")
  endforeach()
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/sanitizer_env.cmake "${body}")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/sanitizer_env.cmake)
endif()

add_subdirectory(deploy)

if(MOURA_FUZZ_TESTS)
  add_subdirectory(fuzz)
endif()
