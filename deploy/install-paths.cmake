# Run at install time (install(SCRIPT) in deploy/CMakeLists.txt, by `cmake --install` and by cpack).
# Installs the files that name install paths, with the paths of this install:
#   the unit             -> <prefix>/lib/systemd/system/moura.service
#   station.toml, dds.xml -> <sysconfdir>/moura/
# where <sysconfdir> is /etc for the prefixes / and /usr (as GNUInstallDirs has it), else <prefix>/etc.
# The files in the source tree carry the package's paths (/usr/bin/moura, /etc/moura/,
# /usr/share/doc/moura); they are rewritten only when this install's differ.
# An existing configuration is never overwritten (a source install over a configured station): the
# new file is installed beside it as <name>.new, as dpkg does with a changed conffile.

function(moura_absolute out dir)
  if(IS_ABSOLUTE "${dir}")
    set(${out} "${dir}" PARENT_SCOPE)
  else()
    set(${out} "${CMAKE_INSTALL_PREFIX}/${dir}" PARENT_SCOPE)
  endif()
endfunction()

if(CMAKE_INSTALL_PREFIX STREQUAL "/usr" OR CMAKE_INSTALL_PREFIX STREQUAL "/")
  set(moura_etc "/etc")
else()
  moura_absolute(moura_etc "${MOURA_INSTALL_SYSCONFDIR}")
endif()
moura_absolute(moura_bin "${MOURA_INSTALL_BINDIR}")
moura_absolute(moura_doc "${MOURA_INSTALL_DOCDIR}")
moura_absolute(moura_unit_dir "${MOURA_SYSTEMD_UNIT_DIR}")

set(moura_staging "${MOURA_DEPLOY_BINARY_DIR}/install-staging")
file(MAKE_DIRECTORY "${moura_staging}")

# Copies `src` to the staging folder as `name`, with the package's paths replaced by this install's.
function(moura_stage src name)
  file(READ "${src}" text)
  string(REPLACE "/usr/bin/moura" "${moura_bin}/moura" text "${text}")
  string(REPLACE "/etc/moura/" "${moura_etc}/moura/" text "${text}")
  string(REPLACE "/usr/share/doc/moura" "${moura_doc}" text "${text}")
  file(WRITE "${moura_staging}/${name}" "${text}")
endfunction()

moura_stage("${MOURA_DEPLOY_SOURCE_DIR}/systemd/moura.service" moura.service)
file(INSTALL DESTINATION "${moura_unit_dir}" TYPE FILE FILES "${moura_staging}/moura.service")

moura_stage("${MOURA_CONFIG_SOURCE_DIR}/station.toml" station.toml)
moura_stage("${MOURA_DEPLOY_SOURCE_DIR}/dds/station.xml" dds.xml)
foreach(name station.toml dds.xml)
  set(target "$ENV{DESTDIR}${moura_etc}/moura/${name}")
  if(EXISTS "${target}")
    file(READ "${target}" current)
    file(READ "${moura_staging}/${name}" shipped)
    if(NOT current STREQUAL shipped)
      file(RENAME "${moura_staging}/${name}" "${moura_staging}/${name}.new")
      message(STATUS "Kept ${target} (edited): the shipped one is beside it as ${name}.new")
      set(name "${name}.new")
    endif()
  endif()
  file(INSTALL DESTINATION "${moura_etc}/moura" TYPE FILE FILES "${moura_staging}/${name}")
endforeach()
