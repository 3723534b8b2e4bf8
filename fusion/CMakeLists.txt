# moura_fusion: the science (instrument model, calibration, filters, alignment, estimators, storm
# detection) and the value types every layer shares. Pure and deterministic: no I/O, no clocks.
file(GLOB MOURA_FUSION_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(moura_fusion STATIC ${MOURA_FUSION_SOURCES})
target_include_directories(moura_fusion PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(moura_fusion PUBLIC fmt::fmt Eigen3::Eigen ZLIB::ZLIB cereal::cereal)
