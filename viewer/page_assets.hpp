#pragma once
// The viewer page's front-end, embedded into the binary at build time (page_assets.cpp): the
// esbuild bundle of viewer/web/src/main.js (three.js included) and the page template
// viewer/web/src/page.html. `primereach view` needs no file and no network at run time.
#include <string_view>

namespace pr::viewer {

/// The minified IIFE script (viewer_bundle.js), as bundled.
std::string_view page_bundle();
/// page.html with its markers (see view_page.hpp) still in place.
std::string_view page_template();

}  // namespace pr::viewer
