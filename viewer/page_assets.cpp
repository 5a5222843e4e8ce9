// The viewer's embedded files: the front-end bundle and the page template, pulled into .rodata
// with the assembler's .incbin (paths given by viewer/CMakeLists.txt; the object is rebuilt when
// either file changes). .incbin adds no trailing NUL, so the sizes come from end − start.
#include "viewer/page_assets.hpp"

#ifndef PR_VIEWER_BUNDLE
#error "PR_VIEWER_BUNDLE (the esbuild bundle's path) is set by viewer/CMakeLists.txt"
#endif
#ifndef PR_VIEWER_TEMPLATE
#error "PR_VIEWER_TEMPLATE (viewer/web/src/page.html) is set by viewer/CMakeLists.txt"
#endif

// Hidden globals: visible to this object's C++ references, never exported from the binary.
asm(R"(
  .pushsection .rodata.pr_viewer_assets, "a", @progbits
  .balign 16
  .globl pr_viewer_bundle_start, pr_viewer_bundle_end, pr_viewer_template_start, pr_viewer_template_end
  .hidden pr_viewer_bundle_start, pr_viewer_bundle_end, pr_viewer_template_start, pr_viewer_template_end
pr_viewer_bundle_start:
  .incbin ")" PR_VIEWER_BUNDLE R"("
pr_viewer_bundle_end:
  .balign 16
pr_viewer_template_start:
  .incbin ")" PR_VIEWER_TEMPLATE R"("
pr_viewer_template_end:
  .popsection
)");

extern "C" {
extern const char pr_viewer_bundle_start[], pr_viewer_bundle_end[];
extern const char pr_viewer_template_start[], pr_viewer_template_end[];
}

namespace pr::viewer {

std::string_view page_bundle() {
  return {pr_viewer_bundle_start, static_cast<std::size_t>(pr_viewer_bundle_end - pr_viewer_bundle_start)};
}

std::string_view page_template() {
  return {pr_viewer_template_start, static_cast<std::size_t>(pr_viewer_template_end - pr_viewer_template_start)};
}

}  // namespace pr::viewer
