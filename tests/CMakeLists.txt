find_package(GTest REQUIRED)
include(GoogleTest)

# Where the bundled real data lives; tests that need it skip cleanly when it is absent.
set(PR_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "primereach data path")

file(GLOB PR_TEST_UTIL_SRC CONFIGURE_DEPENDS util/*.cpp)
add_library(pr_test_util STATIC ${PR_TEST_UTIL_SRC})
target_include_directories(pr_test_util PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pr_test_util PUBLIC pr_graphs GTest::gtest)
target_compile_definitions(pr_test_util PUBLIC
  PR_DATA_DIR="${PR_DATA_DIR}"
  PR_TESTDATA_DIR="${CMAKE_CURRENT_SOURCE_DIR}/testdata"
  PR_BINARY="$<TARGET_FILE:primereach>")

# One executable per folder: tests/<area>/*_test.cpp -> <area>_tests. Few large executables instead
# of one per file: their sources are compiled in unity batches and each links once, which is what
# keeps a clean build short (docs/benchmarks.md, "Build and CI"). Every test is still its own ctest
# test (gtest_discover_tests), so ctest -R and -j work per test as before.
file(GLOB PR_TEST_AREAS LIST_DIRECTORIES true CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*)
foreach(area_dir ${PR_TEST_AREAS})
  file(GLOB area_src CONFIGURE_DEPENDS ${area_dir}/*_test.cpp)
  if(NOT area_src)
    continue()
  endif()
  get_filename_component(area ${area_dir} NAME)
  set(name ${area}_tests)
  add_executable(${name} ${area_src})
  if(area STREQUAL "model")
    target_link_libraries(${name} PRIVATE pr_test_util pr_model GTest::gtest_main)  # libtorch: only here
    pr_link_libtorch(${name})
  elseif(area STREQUAL "viewer")
    target_link_libraries(${name} PRIVATE pr_test_util pr_viewer GTest::gtest_main)
  else()
    target_link_libraries(${name} PRIVATE pr_test_util GTest::gtest_main)
  endif()
  add_dependencies(${name} primereach)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 600)
endforeach()
# The tests that wait rather than work take no CPU slot (tests/waiting_tests.cmake).
set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_SOURCE_DIR}/waiting_tests.cmake)

# The custom-graph example is run by a test (a graph built in code with a user node).
if(TARGET example_custom_graph)
  add_dependencies(graphs_tests example_custom_graph)
  target_compile_definitions(graphs_tests PRIVATE PR_EXAMPLE_CUSTOM_GRAPH="$<TARGET_FILE:example_custom_graph>")
endif()
