find_package(GTest REQUIRED)
include(GoogleTest)

file(GLOB_RECURSE MOTIONSPACE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(motionspace_tests test_main.cpp ${MOTIONSPACE_TEST_SOURCES})
target_include_directories(motionspace_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(motionspace_tests PRIVATE motionspace::core motionspace::process GTest::gtest PkgConfig::MOTIONSPACE_STB TinyGLTF::TinyGLTF)
target_link_options(motionspace_tests PRIVATE ${MOTIONSPACE_EXECUTABLE_LINK_OPTIONS})
target_precompile_headers(motionspace_tests REUSE_FROM motionspace_core)
target_compile_options(motionspace_tests PRIVATE ${MOTIONSPACE_WARNING_FLAGS})
target_compile_definitions(motionspace_tests PRIVATE
  MOTIONSPACE_CLI_PATH="$<TARGET_FILE:motionspace>"
  MOTIONSPACE_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(motionspace_tests motionspace)
gtest_discover_tests(motionspace_tests DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 600)

# Fuzzing every file parser with libFuzzer (clang; tests/fuzz/run.sh) for a few seconds per
# target (scripts/fuzz.sh runs a campaign of 10^6 executions each); skipped without clang.
find_program(MOTIONSPACE_CLANGXX NAMES clang++ clang++-14)
if(MOTIONSPACE_CLANGXX)
  set(MOTIONSPACE_FUZZ_SECONDS 10 CACHE STRING "seconds each fuzz target runs in the test")
  add_test(NAME Fuzz COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/run.sh ${MOTIONSPACE_CLANGXX} ${PROJECT_BINARY_DIR}
           ${MOTIONSPACE_FUZZ_SECONDS} $<TARGET_FILE:motionspace>)
  set_tests_properties(Fuzz PROPERTIES TIMEOUT 900)
else()
  message(STATUS "clang++ not found: the fuzz test is not built (install clang and libclang-rt-14-dev)")
endif()

# The installed package: `cmake --install` into a scratch prefix, then the embedding example
# (examples/cpp_embedding) configured with find_package(motionspace), built and run against it.
add_test(NAME InstalledPackage COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_BINARY_DIR}
  ${PROJECT_SOURCE_DIR}/examples/cpp_embedding ${CMAKE_CURRENT_BINARY_DIR}/consumer)
set_tests_properties(InstalledPackage PROPERTIES TIMEOUT 600)
