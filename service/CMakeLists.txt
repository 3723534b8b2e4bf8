# moura_service: the daemon and its I/O, and the subcommands of the `moura` executable.
configure_file(version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/service/version.hpp @ONLY)

file(GLOB MOURA_SERVICE_SOURCES CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
list(REMOVE_ITEM MOURA_SERVICE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
add_library(moura_service STATIC ${MOURA_SERVICE_SOURCES})
target_include_directories(moura_service PUBLIC ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(moura_service PUBLIC moura_intermagnet moura_fusion tomlplusplus::tomlplusplus CLI11::CLI11
                      nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt)

add_executable(moura main.cpp)
target_link_libraries(moura PRIVATE moura_service)
# The executable sits at build/moura.
set_target_properties(moura PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
install(TARGETS moura RUNTIME DESTINATION bin)
