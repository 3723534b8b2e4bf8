# moura_fusion: the science (instrument model, calibration, filters, alignment, estimators, storm
# detection). Pure and deterministic: no I/O, no clocks. It stands on core/ only.
file(GLOB MOURA_FUSION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(MOURA_FUZZERS_ONLY)
  # The fuzz sub-build (tests/fuzz) links only the frame parsing and checking side: compiling the
  # estimators too (joint_fit.cpp, comparison.cpp, …) under clang's ASan at -O2 cost most of its time,
  # for objects no fuzzer linked. A fuzzer that comes to need another file fails its link (undefined
  # reference): add the file here.
  set(MOURA_FUSION_SOURCES calibrator.cpp frame_check.cpp instrument_model.cpp raw_frame.cpp)
endif()
add_library(moura_fusion STATIC ${MOURA_FUSION_SOURCES})
target_include_directories(moura_fusion PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(moura_fusion PUBLIC moura_core fmt::fmt Eigen3::Eigen ZLIB::ZLIB PkgConfig::ISAL cereal::cereal)
