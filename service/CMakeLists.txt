# service/: the daemon and its I/O, the offline tools, and the `moura` executable: a front end that runs
# the offline tools itself and loads the module moura-daemon.so for everything else (docs/architecture.md §2).
configure_file(version.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/service/version.hpp @ONLY)
# The shipped configuration, compiled in for `moura demo` (configure runs again when the file changes).
file(READ ${PROJECT_SOURCE_DIR}/config/moura-qm.toml MOURA_DEFAULT_CONFIG)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/config/moura-qm.toml)
configure_file(default_config.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/service/default_config.hpp @ONLY)

# The libraries, by what they need. A new file goes where its needs are: in cli/ when it is an offline
# tool (core/, fusion/, IAGA-2002, files: no network, DDS, SQLite or systemd), in cli/daemon/ when it is a
# subcommand that runs or reads the service, in dds/ when it speaks DDS, and otherwise in service/
# itself, which is the daemon (moura_service) except for the few files the lists below give to a
# library of their own. cli/fetch.cpp, the one tool that needs libcurl, is a library of its own.
set(MOURA_CONFIG_SOURCES config.cpp)                                # the TOML loader
set(MOURA_COMMON_SOURCES atomic_file.cpp raw_frame_file.cpp rows.cpp)  # what the tools share with the daemon
set(MOURA_STORE_SOURCES store.cpp)                                  # SQLite
set(MOURA_REPORT_SOURCES report.cpp export.cpp)                     # the nightly report and IAGA-2002 export, through Store
set(MOURA_HAPI_SOURCES hapi_server.cpp)                             # the HAPI server over the store (cpp-httplib)
file(GLOB MOURA_DAEMON_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM MOURA_DAEMON_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.cpp)
foreach(src ${MOURA_CONFIG_SOURCES} ${MOURA_COMMON_SOURCES} ${MOURA_STORE_SOURCES} ${MOURA_REPORT_SOURCES}
            ${MOURA_HAPI_SOURCES})
  list(REMOVE_ITEM MOURA_DAEMON_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/${src})
endforeach()
file(GLOB MOURA_TOOL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
set(MOURA_FETCH_SOURCES cli/fetch.cpp)                              # fetch (INTERMAGNET, libcurl)
list(REMOVE_ITEM MOURA_TOOL_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/${MOURA_FETCH_SOURCES})
file(GLOB MOURA_DAEMON_COMMAND_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/daemon/*.cpp)
file(GLOB MOURA_DDS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/dds/*.cpp)
find_package(Threads REQUIRED)

# The include roots of everything here: the repository, and the headers configured above.
add_library(moura_service_headers INTERFACE)
target_include_directories(moura_service_headers INTERFACE ${PROJECT_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/generated)

add_library(moura_config STATIC ${MOURA_CONFIG_SOURCES})
target_link_libraries(moura_config PUBLIC moura_service_headers moura_fusion moura_iaga2002 tomlplusplus::tomlplusplus fmt::fmt)

add_library(moura_common STATIC ${MOURA_COMMON_SOURCES})
target_link_libraries(moura_common PUBLIC moura_service_headers moura_fusion fmt::fmt)

# The offline tools: iaga, filter, storms, compare, config check, simulate, calibrate (the front end
# runs them), and fetch, which needs libcurl (the module runs it).
add_library(moura_tools STATIC ${MOURA_TOOL_SOURCES})
target_link_libraries(moura_tools PUBLIC moura_common moura_config moura_iaga2002 moura_fusion CLI11::CLI11
                                         nlohmann_json::nlohmann_json fmt::fmt)
add_library(moura_fetch STATIC ${MOURA_FETCH_SOURCES})
target_link_libraries(moura_fetch PUBLIC moura_tools moura_intermagnet CLI11::CLI11 fmt::fmt)
if(MOURA_SANITIZE)
  # Under the sanitizers most of a tool's compile time is the instrumented code of what it instantiates
  # (nlohmann::json, fmt, CLI11, the containers), the same in every file: compiled as two unity files of
  # five, that code is generated once per batch (the ten files: 223 CPU-s apart, 91 as two unity files;
  # docs/benchmarks.md, CI time). The other builds keep one object per file (ccache, and the
  # includes each file must have).
  set_target_properties(moura_tools PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 5)
endif()

# The DDS types, compiled from the IDL by idlc (C, designated initialisers: docs/architecture.md §5).
idlc_generate(TARGET moura_idl FILES ${CMAKE_CURRENT_SOURCE_DIR}/dds/moura.idl DEFAULT_EXTENSIBILITY final)
install(FILES ${CMAKE_CURRENT_SOURCE_DIR}/dds/moura.idl DESTINATION share/moura/idl)
# Compiled here, once: the generated source is known only in this directory.
add_library(moura_dds_types STATIC)
target_link_libraries(moura_dds_types PRIVATE moura_idl PUBLIC CycloneDDS::ddsc)
target_include_directories(moura_dds_types PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
set_target_properties(moura_dds_types PROPERTIES LINKER_LANGUAGE C)

add_library(moura_dds STATIC ${MOURA_DDS_SOURCES})
target_link_libraries(moura_dds PUBLIC moura_service_headers moura_fusion moura_dds_types nlohmann_json::nlohmann_json
                                       fmt::fmt)

add_library(moura_store STATIC ${MOURA_STORE_SOURCES})
target_link_libraries(moura_store PUBLIC moura_service_headers SQLite::SQLite3 fmt::fmt)

add_library(moura_report STATIC ${MOURA_REPORT_SOURCES})
target_link_libraries(moura_report PUBLIC moura_store moura_common moura_intermagnet nlohmann_json::nlohmann_json fmt::fmt)

add_library(moura_hapi STATIC ${MOURA_HAPI_SOURCES})
target_link_libraries(moura_hapi PUBLIC moura_store moura_intermagnet PkgConfig::HTTPLIB OpenSSL::SSL Threads::Threads
                                        spdlog::spdlog nlohmann_json::nlohmann_json fmt::fmt)

# The daemon: the hub, its input, journal, reference thread and systemd.
add_library(moura_service STATIC ${MOURA_DAEMON_SOURCES})
target_link_libraries(moura_service PUBLIC moura_config moura_common moura_store moura_report moura_hapi moura_dds
                                           moura_intermagnet moura_fusion Threads::Threads spdlog::spdlog fmt::fmt
                                           PkgConfig::SYSTEMD util)

# The module: today's whole `moura` (every subcommand, and the full help), as one shared object that the
# front end loads on demand (dlopen) and calls through its one exported function, moura_daemon_main
# (service/cli/daemon_module.hpp); the version script keeps every other symbol its own, so that its copy of
# the libraries it shares with the front end never binds to the front end's. Beside build/moura in the
# build tree, in <prefix>/lib/moura/ when installed: where the front end looks, from its own path.
add_library(moura_daemon MODULE ${MOURA_DAEMON_COMMAND_SOURCES})
target_link_libraries(moura_daemon PRIVATE moura_tools moura_fetch moura_service CLI11::CLI11)
target_link_options(moura_daemon PRIVATE "-Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/cli/daemon/module.map")
if(NOT MOURA_SANITIZE)
  target_link_options(moura_daemon PRIVATE -Wl,--no-undefined)  # a missing library fails the link, not the dlopen
endif()
set_target_properties(moura_daemon PROPERTIES PREFIX "" OUTPUT_NAME moura-daemon SUFFIX .so
                                              LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}
                                              LINK_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/daemon/module.map)
install(TARGETS moura_daemon LIBRARY DESTINATION lib/moura)
if(MOURA_SANITIZE)
  # The subcommands that run or read the service, as the tools above: unity files of five.
  set_target_properties(moura_daemon PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 5)
endif()

# The executable, the front end: the offline tools and the loader of the module, and no more (no libcurl,
# DDS, SQLite, systemd, cpp-httplib or OpenSSL: checked below, and by tests/service/front_end_test.cpp).
add_executable(moura main.cpp)
target_link_libraries(moura PRIVATE moura_tools CLI11::CLI11 ${CMAKE_DL_LIBS})
target_link_options(moura PRIVATE -Wl,--as-needed)
add_dependencies(moura moura_daemon)  # what runs build/moura needs the module beside it
# The executable sits at build/moura.
set_target_properties(moura PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
install(TARGETS moura RUNTIME DESTINATION bin)

# The offline tools link none of Cyclone DDS, SQLite or systemd (nor a library that does): checked here,
# at configure time, over every library they link, directly or through another.
function(moura_link_closure target out)
  set(seen)
  set(todo ${target})
  while(todo)
    list(POP_FRONT todo t)
    if(t IN_LIST seen OR NOT TARGET ${t})
      continue()
    endif()
    list(APPEND seen ${t})
    get_target_property(type ${t} TYPE)
    set(props INTERFACE_LINK_LIBRARIES)
    if(NOT type STREQUAL "INTERFACE_LIBRARY")
      list(APPEND props LINK_LIBRARIES)
    endif()
    foreach(prop ${props})
      get_target_property(libs ${t} ${prop})
      if(libs)
        foreach(l ${libs})
          string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" l "${l}")
          list(APPEND todo ${l})
        endforeach()
      endif()
    endforeach()
  endwhile()
  set(${out} ${seen} PARENT_SCOPE)
endfunction()
# The offline tools and the front end link none of libcurl, Cyclone DDS, SQLite, systemd, cpp-httplib
# or OpenSSL (nor a library that does), so that `moura iaga info` loads none of them.
foreach(target moura_tools moura)
  moura_link_closure(${target} links)
  foreach(forbidden CURL::libcurl CycloneDDS::ddsc SQLite::SQLite3 PkgConfig::SYSTEMD PkgConfig::HTTPLIB OpenSSL::SSL
                    moura_intermagnet moura_fetch moura_dds_types moura_dds moura_store moura_report moura_hapi
                    moura_service moura_daemon)
    if(forbidden IN_LIST links)
      message(FATAL_ERROR "${target} (the offline tools, or the `moura` front end) links ${forbidden}: they must "
                          "need no libcurl, DDS, SQLite, systemd or cpp-httplib (service/CMakeLists.txt)")
    endif()
  endforeach()
endforeach()

# Everything the module links statically is compiled as position-independent code (it is a shared
# object); the front end and the tests link the same libraries.
moura_link_closure(moura_daemon MOURA_DAEMON_LINKS)
foreach(t ${MOURA_DAEMON_LINKS})
  if(TARGET ${t})
    get_target_property(type ${t} TYPE)
    get_target_property(imported ${t} IMPORTED)
    if(type MATCHES "^(STATIC|OBJECT)_LIBRARY$" AND NOT imported)
      set_target_properties(${t} PROPERTIES POSITION_INDEPENDENT_CODE ON)
    endif()
  endif()
endforeach()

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
add_dependencies(moura_report moura_report_assets)
