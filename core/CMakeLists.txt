# moura_core: the base that fusion/ and intermagnet/ both stand on (time, errors, number text, the small
# shared helpers). It includes nothing of the project (docs/architecture.md) and does no I/O.
file(GLOB MOURA_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(moura_core STATIC ${MOURA_CORE_SOURCES})
target_include_directories(moura_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(moura_core PUBLIC fmt::fmt)
