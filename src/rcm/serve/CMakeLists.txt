# serve/: `rcm serve`, the matching service (match_service) and its HTTP
# layer (http_server, cpp-httplib) with the page of web/ built in. Above
# rcm_cv (matchers, image decoding, match files) and rcm_geometry (RANSAC).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

set(RCM_WEB_FILES app.js favicon.svg index.html openapi.yaml style.css)
set(RCM_WEB_DIR ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(RCM_WEB_DEPENDS "")
foreach(f IN LISTS RCM_WEB_FILES)
  list(APPEND RCM_WEB_DEPENDS ${RCM_WEB_DIR}/${f})
endforeach()
set(RCM_WEB_ASSETS_CC ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cc)
# The list travels comma-separated: a ';' would split the command line.
string(REPLACE ";" "," RCM_WEB_FILES_ARG "${RCM_WEB_FILES}")
add_custom_command(
  OUTPUT ${RCM_WEB_ASSETS_CC}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${RCM_WEB_ASSETS_CC} -DBASE_DIR=${RCM_WEB_DIR}
          -DFILES=${RCM_WEB_FILES_ARG} -P ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${RCM_WEB_DEPENDS} ${PROJECT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the rcm serve page (src/rcm/serve/web/)"
  VERBATIM)

rcm_add_library(rcm_serve)
target_sources(rcm_serve PRIVATE match_service.cc http_server.cc ${RCM_WEB_ASSETS_CC})
target_link_libraries(rcm_serve PUBLIC rcm_cv PRIVATE PkgConfig::CPP_HTTPLIB)

rcm_add_test(serve match_service SOURCES match_service_test.cc LIBS rcm_serve)
rcm_add_test(serve http_server SOURCES http_server_test.cc LIBS rcm_serve PkgConfig::CPP_HTTPLIB)
