# intermagnet/: IAGA-2002 (reader, writer, frame conversion) and HAPI CSV, which need no network, in
# moura_iaga2002; the INTERMAGNET web clients (http, reference_client: libcurl) in moura_intermagnet,
# which has both. The offline tools and the `moura` front end link only the first (service/CMakeLists.txt).
set(MOURA_INTERMAGNET_WEB_SOURCES http.cpp reference_client.cpp)
file(GLOB MOURA_IAGA2002_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
foreach(src ${MOURA_INTERMAGNET_WEB_SOURCES})
  list(REMOVE_ITEM MOURA_IAGA2002_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/${src})
endforeach()
add_library(moura_iaga2002 STATIC ${MOURA_IAGA2002_SOURCES})
target_include_directories(moura_iaga2002 PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(moura_iaga2002 PUBLIC moura_core fmt::fmt)

add_library(moura_intermagnet STATIC ${MOURA_INTERMAGNET_WEB_SOURCES})
target_link_libraries(moura_intermagnet PUBLIC moura_iaga2002 moura_core fmt::fmt CURL::libcurl)
