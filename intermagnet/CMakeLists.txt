# moura_intermagnet: IAGA-2002 (reader, writer, frame conversion) and the INTERMAGNET web clients.
file(GLOB MOURA_INTERMAGNET_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(moura_intermagnet STATIC ${MOURA_INTERMAGNET_SOURCES})
target_include_directories(moura_intermagnet PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(moura_intermagnet PUBLIC moura_core fmt::fmt CURL::libcurl)
