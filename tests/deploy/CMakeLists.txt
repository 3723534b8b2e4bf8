# Deployment: the systemd unit, the station's configuration and DDS template, the Debian package.
# Shell scripts, each bounded in time; DDS on loopback only (station_dds.sh runs a copy on lo).
add_test(NAME deploy.unit_verify
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/unit_verify.sh ${PROJECT_SOURCE_DIR}/deploy/systemd/moura.service $<TARGET_FILE:moura>)
add_test(NAME deploy.station_config
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/station_config.sh $<TARGET_FILE:moura>
                 ${PROJECT_SOURCE_DIR}/config/station.toml ${PROJECT_SOURCE_DIR}/config/moura-qm.toml
                 ${PROJECT_SOURCE_DIR}/deploy/dds/station.xml)
# Domain 225: a domain of its own, so that parallel DDS tests never hear each other.
add_test(NAME deploy.station_dds
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/station_dds.sh $<TARGET_FILE:moura> ${PROJECT_SOURCE_DIR}/deploy/dds/station.xml 225)
# cpack from the build tree (twice: install, then an upgrade), then dpkg into a throwaway root.
add_test(NAME deploy.package
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/package.sh ${PROJECT_BINARY_DIR} ${PROJECT_VERSION} ${CMAKE_CPACK_COMMAND})

# A client built from the installed IDL only (domain 226) receives the samples of `moura serve`.
add_test(NAME deploy.idl_subscriber
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/idl_subscriber.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} 226)

# deploy/reprocess/ under GNU parallel with a stand-in for `moura reprocess`: months in order, a failed
# month stops its station, a run again takes up there (the real reprocessing: service_reprocess_scheduler_test).
add_test(NAME deploy.reprocess_scripts
         COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/reprocess_scripts.sh ${PROJECT_SOURCE_DIR}/deploy/reprocess)

set_tests_properties(deploy.unit_verify deploy.station_config deploy.station_dds deploy.idl_subscriber deploy.reprocess_scripts
                     PROPERTIES
                     LABELS "integration;deploy" TIMEOUT 120)
set_tests_properties(deploy.package PROPERTIES
                     LABELS "integration;deploy" TIMEOUT 600)
if(MOURA_SANITIZE)
  # The sanitized `moura` these scripts run writes its reports where sanitizers.reports looks (../CMakeLists.txt).
  get_property(deploy_tests DIRECTORY PROPERTY TESTS)
  set_tests_properties(${deploy_tests} PROPERTIES ENVIRONMENT "${MOURA_SANITIZER_ENV}"
                       FIXTURES_REQUIRED moura_sanitizer_reports)
endif()
