# moura_service: the daemon and its I/O, and the subcommands of the `moura` executable.
configure_file(version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/service/version.hpp @ONLY)
# The shipped configuration, compiled in for `moura demo` (configure runs again when the file changes).
file(READ ${PROJECT_SOURCE_DIR}/config/moura-qm.toml MOURA_DEFAULT_CONFIG)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/config/moura-qm.toml)
configure_file(default_config.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/service/default_config.hpp @ONLY)

file(GLOB MOURA_SERVICE_SOURCES CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/cli/daemon/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/dds/*.cpp)
list(REMOVE_ITEM MOURA_SERVICE_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
# The DDS types, compiled from the IDL by idlc (C, designated initialisers: DESIGN.md §5).
idlc_generate(TARGET moura_idl FILES ${CMAKE_CURRENT_SOURCE_DIR}/dds/moura.idl DEFAULT_EXTENSIBILITY final)
install(FILES ${CMAKE_CURRENT_SOURCE_DIR}/dds/moura.idl DESTINATION share/moura/idl)
# Compiled here, once: the generated source is known only in this directory.
add_library(moura_dds_types STATIC)
target_link_libraries(moura_dds_types PRIVATE moura_idl PUBLIC CycloneDDS::ddsc)
target_include_directories(moura_dds_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
set_target_properties(moura_dds_types PROPERTIES LINKER_LANGUAGE C)

add_library(moura_service STATIC ${MOURA_SERVICE_SOURCES})
target_include_directories(moura_service PUBLIC ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)
find_package(Threads REQUIRED)
target_link_libraries(moura_service PUBLIC moura_intermagnet moura_fusion tomlplusplus::tomlplusplus Threads::Threads CLI11::CLI11
                      nlohmann_json::nlohmann_json spdlog::spdlog fmt::fmt moura_dds_types SQLite::SQLite3 PkgConfig::SYSTEMD util)

add_executable(moura main.cpp)
target_link_libraries(moura PRIVATE moura_service)
# The executable sits at build/moura.
set_target_properties(moura PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
install(TARGETS moura RUNTIME DESTINATION bin)

# The nightly report's page embeds uPlot (npm, pinned in service/report/web/package-lock.json) and its own
# template and script; all are compiled into the binary so that the page opens with no network.
set(MOURA_REPORT_WEB ${CMAKE_CURRENT_SOURCE_DIR}/report/web)
set(MOURA_UPLOT_JS ${MOURA_REPORT_WEB}/node_modules/uplot/dist/uPlot.iife.min.js)
set(MOURA_UPLOT_CSS ${MOURA_REPORT_WEB}/node_modules/uplot/dist/uPlot.min.css)
if(NOT EXISTS ${MOURA_UPLOT_JS} OR NOT EXISTS ${MOURA_UPLOT_CSS})
  message(FATAL_ERROR "uPlot is not installed in ${MOURA_REPORT_WEB}/node_modules: run "
                      "`bash deploy/install-deps.sh` (or `npm ci --prefix service/report/web`)")
endif()
set(MOURA_REPORT_ASSETS ${CMAKE_CURRENT_BINARY_DIR}/generated/service/report/assets.hpp)
set(MOURA_REPORT_ASSET_FILES ${MOURA_UPLOT_JS} ${MOURA_UPLOT_CSS} ${MOURA_REPORT_WEB}/page.html
                             ${MOURA_REPORT_WEB}/report.js ${MOURA_REPORT_WEB}/report.css)
add_custom_command(
  OUTPUT ${MOURA_REPORT_ASSETS}
  COMMAND ${CMAKE_COMMAND} -DOUT=${MOURA_REPORT_ASSETS} "-DNAMES=uplot_js;uplot_css;page_html;report_js;report_css"
          "-DFILES=${MOURA_REPORT_ASSET_FILES}" -P ${CMAKE_CURRENT_SOURCE_DIR}/report/embed.cmake
  DEPENDS ${MOURA_REPORT_ASSET_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/report/embed.cmake ${MOURA_REPORT_WEB}/package-lock.json
  COMMENT "Embedding the report page's assets (uPlot, template, script)" VERBATIM)
add_custom_target(moura_report_assets DEPENDS ${MOURA_REPORT_ASSETS})
add_dependencies(moura_service moura_report_assets)
