# cmake -DDIR=<build>/sanitizer-reports -DMODE=clear|check -P sanitizer_reports.cmake
# clear: an empty folder for the run's reports (the sanitizers cannot write into a missing one).
# check: fails, printing each, if any ASan, LeakSanitizer or UBSan report was written there.
if(MODE STREQUAL "clear")
  file(REMOVE_RECURSE ${DIR})
  file(MAKE_DIRECTORY ${DIR})
  return()
endif()
file(GLOB reports ${DIR}/*)
if(reports)
  foreach(report ${reports})
    file(READ ${report} text)
    message("==== ${report}\n${text}")
  endforeach()
  list(LENGTH reports n)
  message(FATAL_ERROR "${n} sanitizer report(s) in ${DIR}, printed above")
endif()
message(STATUS "no sanitizer report in ${DIR}")
