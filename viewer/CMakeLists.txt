# viewer/: what people look at — the self-contained HTML viewer page (primereach view) and the
# stick-figure renderer (primereach render). Not nodes: libraries the app commands use.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CAIRO REQUIRED IMPORTED_TARGET cairo)
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavcodec libavformat libavutil libswscale)

# The page's front-end (viewer/web: three.js from npm, locked by package-lock.json) is bundled by
# esbuild into one script at build time and embedded into the binary; the page needs no network.
set(PR_VIEWER_WEB ${CMAKE_CURRENT_SOURCE_DIR}/web)
set(PR_VIEWER_BUNDLE ${CMAKE_CURRENT_BINARY_DIR}/viewer_bundle.js)
file(GLOB PR_VIEWER_WEB_SRC CONFIGURE_DEPENDS ${PR_VIEWER_WEB}/src/*)
if(NOT EXISTS ${PR_VIEWER_WEB}/node_modules/three)
  message(FATAL_ERROR "viewer/web/node_modules is missing: run scripts/install-deps.sh (npm ci in viewer/web)")
endif()
add_custom_command(
  OUTPUT ${PR_VIEWER_BUNDLE}
  COMMAND ${PR_VIEWER_WEB}/node_modules/.bin/esbuild ${PR_VIEWER_WEB}/src/main.js
          --bundle --minify --format=iife --target=es2020 --log-level=warning --outfile=${PR_VIEWER_BUNDLE}
  DEPENDS ${PR_VIEWER_WEB_SRC} ${PR_VIEWER_WEB}/package-lock.json
  COMMENT "Bundling the viewer page's front-end (esbuild)")
add_custom_target(pr_viewer_bundle DEPENDS ${PR_VIEWER_BUNDLE})

file(GLOB PR_VIEWER_SRC CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(pr_viewer STATIC ${PR_VIEWER_SRC})
add_dependencies(pr_viewer pr_viewer_bundle)
find_package(ZLIB REQUIRED)
target_link_libraries(pr_viewer PUBLIC pr_nodes PRIVATE PkgConfig::CAIRO PkgConfig::FFMPEG ZLIB::ZLIB)
target_compile_definitions(pr_viewer PRIVATE PR_VIEWER_BUNDLE="${PR_VIEWER_BUNDLE}"
                                             PR_VIEWER_TEMPLATE="${PR_VIEWER_WEB}/src/page.html")
# The embedded files are pulled in with .incbin: rebuild when they change.
set_property(SOURCE ${CMAKE_CURRENT_SOURCE_DIR}/page_assets.cpp APPEND PROPERTY OBJECT_DEPENDS
             ${PR_VIEWER_BUNDLE} ${PR_VIEWER_WEB}/src/page.html)
