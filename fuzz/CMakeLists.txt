# One libFuzzer executable per harness: fuzz/<name>_fuzz.cpp -> <name>_fuzz (scripts/fuzz.sh), in the
# ASan+UBSan tree (PR_FUZZ). libFuzzer's coverage instrumentation goes into what the harnesses run:
# the harnesses and the libraries they link (the tests linking those run them instrumented too).
foreach(lib pr_messages pr_nodes pr_graphs pr_model)
  target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link)
endforeach()
file(GLOB PR_FUZZERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cpp)
list(FILTER PR_FUZZERS EXCLUDE REGEX "/checkpoint_fuzz\\.cpp$")
foreach(src ${PR_FUZZERS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE PR_FUZZ_TEMPLATES="${CMAKE_CURRENT_SOURCE_DIR}/templates")
  target_link_libraries(${name} PRIVATE pr_graphs)
  target_compile_options(${name} PRIVATE -fsanitize=fuzzer-no-link)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()

# The checkpoint loader's harness links the model library (libtorch itself is not instrumented).
add_executable(checkpoint_fuzz checkpoint_fuzz.cpp)
target_link_libraries(checkpoint_fuzz PRIVATE pr_model)
pr_link_libtorch(checkpoint_fuzz)
target_compile_options(checkpoint_fuzz PRIVATE -fsanitize=fuzzer-no-link)
target_link_options(checkpoint_fuzz PRIVATE -fsanitize=fuzzer)
