cmake_minimum_required(VERSION 3.22)
project(primereach VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")

option(PR_BUILD_TESTS "Build the GoogleTest suite" ON)
option(PR_BUILD_BENCHMARKS "Build Google Benchmark programs" ON)
option(PR_BUILD_EXAMPLES "Build the examples" ON)
# Sanitizer trees (scripts/sanitizer-tree.sh, used by scripts/test.sh --sanitize and scripts/fuzz.sh):
# PR_SANITIZE=address,undefined or thread instruments every target.
set(PR_SANITIZE "" CACHE STRING "Sanitizers for every target: address,undefined | thread (empty: none)")
if(PR_SANITIZE STREQUAL "address,undefined")
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(PR_SANITIZE STREQUAL "thread")
  add_compile_options(-fsanitize=thread)
  add_link_options(-fsanitize=thread)
elseif(NOT PR_SANITIZE STREQUAL "")
  message(FATAL_ERROR "PR_SANITIZE is address,undefined or thread, not '${PR_SANITIZE}'")
endif()
# The libFuzzer harnesses (fuzz/, scripts/fuzz.sh) are built in the ASan+UBSan tree, beside the
# suite: one instrumented build serves both. Needs clang; the libraries they link are instrumented
# for coverage as well (the tests that link them run so too, at no measurable cost).
option(PR_FUZZ "Also build the fuzz harnesses (clang, with PR_SANITIZE=address,undefined)" OFF)
if(PR_FUZZ AND NOT (CMAKE_CXX_COMPILER_ID STREQUAL "Clang" AND PR_SANITIZE STREQUAL "address,undefined"))
  message(FATAL_ERROR "PR_FUZZ needs clang and ASan+UBSan: scripts/sanitizer-tree.sh address,undefined")
endif()

find_package(TBB REQUIRED)
find_package(cppzmq REQUIRED)
find_package(Eigen3 REQUIRED)
find_package(msgpack CONFIG REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(Torch REQUIRED)
# oneDNN's sgemm for the model's matrix products (model/fast_ops.hpp): libtorch links libdnnl too.
# Found by hand: Debian's dnnl-config.cmake requires the OpenCL headers, which the CPU library
# does not use (and it has no pkg-config file).
find_path(DNNL_INCLUDE_DIR dnnl.h REQUIRED)
find_library(DNNL_LIBRARY dnnl REQUIRED)
add_library(pr_dnnl INTERFACE)
target_include_directories(pr_dnnl INTERFACE ${DNNL_INCLUDE_DIR})
target_link_libraries(pr_dnnl INTERFACE ${DNNL_LIBRARY})
# The checkpoint loader's container check (model/checkpoint_archive.hpp). By pkg-config: Debian's
# libzip-config.cmake fails unless the zipcmp/zipmerge/ziptool binaries (package zip tools) are present.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(Threads REQUIRED)
find_package(OpenSSL REQUIRED)  # SHA-256 of datasets in evaluation results

# Unity builds: each target's sources are compiled in batches of 8, so that the heavy headers
# (libtorch, nlohmann-json, Eigen, TBB) are parsed and their templates compiled once a batch rather
# than once a file: a clean build in about half the time (docs/benchmarks.md, "Build and CI").
# -DPR_UNITY_BUILD=OFF compiles file by file (for a tool that wants one file at a time).
option(PR_UNITY_BUILD "Compile each target's sources in batches (unity build)" ON)
set(CMAKE_UNITY_BUILD ${PR_UNITY_BUILD})
set(CMAKE_UNITY_BUILD_BATCH_SIZE 8)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  # -Wsubobject-linkage: in a unity batch gcc takes a .cpp's anonymous-namespace types for a header's.
  add_compile_options(-Wno-restrict -Wno-subobject-linkage)
endif()

# messages/: plain data types and their msgpack codec.
file(GLOB PR_MESSAGES_SRC CONFIGURE_DEPENDS messages/*.cpp)
add_library(pr_messages STATIC ${PR_MESSAGES_SRC})
target_include_directories(pr_messages PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pr_messages PUBLIC Eigen3::Eigen msgpackc-cxx spdlog::spdlog fmt::fmt)

# Debian's libtorch 1.13 headers do not compile as C++20 with clang 14 (c10::IValue is incomplete
# where libstdc++'s constexpr std::vector needs it): with clang (the sanitizer trees), a target that
# includes them is built as C++17, which our headers also compile as. gcc builds them as C++20.
function(pr_link_libtorch target)
  target_link_libraries(${target} PRIVATE ${TORCH_LIBRARIES})
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    set_target_properties(${target} PROPERTIES CXX_STANDARD 17)
    target_compile_options(${target} PRIVATE -Wno-c++20-extensions)
  endif()
endfunction()

# model/: libtorch code. Kept in few translation units (each costs ~30 s to compile), and out of
# the curation path: the tool starts in milliseconds without it.
# The generator node needs libtorch, so it is built here rather than with the other nodes.
file(GLOB PR_MODEL_SRC CONFIGURE_DEPENDS model/*.cpp)
list(APPEND PR_MODEL_SRC ${CMAKE_CURRENT_SOURCE_DIR}/nodes/generator.cpp)
add_library(pr_model STATIC ${PR_MODEL_SRC})
target_link_libraries(pr_model PUBLIC pr_graphs ${TORCH_LIBRARIES} PkgConfig::LIBZIP pr_dnnl)
pr_link_libtorch(pr_model)

# nodes/: one node per .hpp/.cpp pair, plus the file-format readers they use.
file(GLOB PR_NODES_SRC CONFIGURE_DEPENDS nodes/*.cpp nodes/io/*.cpp nodes/algo/*.cpp nodes/readers/*.cpp nodes/sim/*.cpp nodes/motion/*.cpp nodes/eval/*.cpp nodes/live/*.cpp)
list(FILTER PR_NODES_SRC EXCLUDE REGEX "/nodes/generator\\.cpp$")
add_library(pr_nodes STATIC ${PR_NODES_SRC})
target_link_libraries(pr_nodes PUBLIC pr_messages cppzmq nlohmann_json::nlohmann_json Threads::Threads OpenSSL::Crypto)

# graphs/: TBB flow-graph builder, runner, registry, presets.
file(GLOB PR_GRAPHS_SRC CONFIGURE_DEPENDS graphs/*.cpp)
add_library(pr_graphs STATIC ${PR_GRAPHS_SRC})
target_link_libraries(pr_graphs PUBLIC pr_nodes TBB::tbb)

if(PR_FUZZ)
  add_subdirectory(fuzz)
endif()

# viewer/: the viewer page and the stick-figure renderer (cairo, FFmpeg, the bundled front-end).
add_subdirectory(viewer)

# The command-line tool. Curation runs without libtorch (it starts in milliseconds); model
# commands (train, generate, bench model|features) run in primereach-model, which `primereach`
# hands them to.
file(GLOB PR_APP_SRC CONFIGURE_DEPENDS app/*.cpp)
add_executable(primereach ${PR_APP_SRC})
target_link_libraries(primereach PRIVATE pr_graphs pr_viewer CLI11::CLI11 ${CMAKE_DL_LIBS})

file(GLOB PR_MODEL_APP_SRC CONFIGURE_DEPENDS app/model/*.cpp)
add_executable(primereach-model ${PR_MODEL_APP_SRC} app/blas_check.cpp app/run_cmd.cpp app/live_cmd.cpp app/stop_signals.cpp)
target_link_libraries(primereach-model PRIVATE pr_graphs pr_model CLI11::CLI11 ${CMAKE_DL_LIBS})
pr_link_libtorch(primereach-model)
add_dependencies(primereach primereach-model)

if(PR_BUILD_EXAMPLES)
  file(GLOB PR_EXAMPLES CONFIGURE_DEPENDS examples/*.cpp)
  foreach(src ${PR_EXAMPLES})
    get_filename_component(name ${src} NAME_WE)
    add_executable(example_${name} ${src})
    target_link_libraries(example_${name} PRIVATE pr_graphs)
  endforeach()
endif()

if(PR_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
