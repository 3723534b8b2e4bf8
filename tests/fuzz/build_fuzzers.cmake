# cmake -DSOURCE=... -DBUILD=... -DCC=clang -DCXX=clang++ -P build_fuzzers.cmake
set(flags "-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -fsanitize=fuzzer-no-link")
execute_process(
  COMMAND ${CMAKE_COMMAND} -S ${SOURCE} -B ${BUILD} -DCMAKE_C_COMPILER=${CC} -DCMAKE_CXX_COMPILER=${CXX}
          -DCMAKE_BUILD_TYPE=RelWithDebInfo -DMOURA_FUZZERS_ONLY=ON -DMOURA_WERROR=ON
          "-DCMAKE_C_FLAGS=${flags}" "-DCMAKE_CXX_FLAGS=${flags}"
          "-DCMAKE_EXE_LINKER_FLAGS=-fsanitize=address,undefined"
  RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "configuring the fuzz build failed (${rc})")
endif()
include(ProcessorCount)
ProcessorCount(n)
execute_process(COMMAND ${CMAKE_COMMAND} --build ${BUILD} -j${n} RESULT_VARIABLE rc)
if(NOT rc EQUAL 0)
  message(FATAL_ERROR "building the fuzzers failed (${rc})")
endif()
