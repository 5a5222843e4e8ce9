# One libFuzzer executable per harness: fuzz/<name>_fuzz.cpp -> <name>_fuzz (scripts/fuzz.sh).
file(GLOB PR_FUZZERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_fuzz.cpp)
list(FILTER PR_FUZZERS EXCLUDE REGEX "/checkpoint_fuzz\\.cpp$")
foreach(src ${PR_FUZZERS})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE PR_FUZZ_TEMPLATES="${CMAKE_CURRENT_SOURCE_DIR}/templates")
  target_link_libraries(${name} PRIVATE pr_graphs)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
endforeach()

# The checkpoint loader needs libtorch, whose Debian 1.13 headers clang 14 compiles only as C++17
# (as C++20, c10::IValue is incomplete where std::vector needs it): the model sources the loader
# uses are built again here, instrumented, in C++17. libtorch itself is not instrumented.
find_package(Torch REQUIRED)
add_library(pr_model_fuzz STATIC
  ${PROJECT_SOURCE_DIR}/model/denoiser.cpp ${PROJECT_SOURCE_DIR}/model/diffusion.cpp
  ${PROJECT_SOURCE_DIR}/model/fast_ops.cpp ${PROJECT_SOURCE_DIR}/model/motion_torch.cpp
  ${PROJECT_SOURCE_DIR}/model/training.cpp ${PROJECT_SOURCE_DIR}/model/checkpoint_archive.cpp)
set_target_properties(pr_model_fuzz PROPERTIES CXX_STANDARD 17)
# Our headers use a few C++20 features clang 14 also accepts in C++17 (defaulted comparisons).
target_compile_options(pr_model_fuzz PUBLIC -Wno-c++20-extensions)
target_include_directories(pr_model_fuzz PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(pr_model_fuzz PUBLIC pr_graphs ${TORCH_LIBRARIES} PkgConfig::LIBZIP pr_dnnl)
add_executable(checkpoint_fuzz checkpoint_fuzz.cpp)
set_target_properties(checkpoint_fuzz PROPERTIES CXX_STANDARD 17)
target_link_libraries(checkpoint_fuzz PRIVATE pr_model_fuzz)
target_link_options(checkpoint_fuzz PRIVATE -fsanitize=fuzzer)
