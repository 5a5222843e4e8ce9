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

# One executable per test file: tests/<area>/<name>_test.cpp -> test_<name>.
file(GLOB_RECURSE PR_TESTS CONFIGURE_DEPENDS */*_test.cpp)
foreach(src ${PR_TESTS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  if(src MATCHES "/model/|/generator_test" AND TARGET pr_model)
    target_link_libraries(${name} PRIVATE pr_test_util pr_model GTest::gtest_main)
  elseif(src MATCHES "/viewer/")
    target_link_libraries(${name} PRIVATE pr_test_util pr_viewer GTest::gtest_main)
  else()
    target_link_libraries(${name} PRIVATE pr_test_util GTest::gtest_main)
  endif()
  add_dependencies(${name} primereach)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endforeach()

# The custom-graph example is run by a test (a graph built in code with a user node).
if(TARGET example_custom_graph)
  add_dependencies(dag_graph_test example_custom_graph)
  target_compile_definitions(dag_graph_test PRIVATE PR_EXAMPLE_CUSTOM_GRAPH="$<TARGET_FILE:example_custom_graph>")
endif()
