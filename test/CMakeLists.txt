find_package(GTest REQUIRED)
include(GoogleTest)

# The heap detector of the allocation-free proofs (support/heap_guard.hpp): linked into a test
# executable it interposes the malloc family (ASan: the sanitizer's allocator hooks), so it
# sees every heap call of the process, including those of the solvers in slungload_instances.
add_library(slungload_heap_guard STATIC support/heap_guard.cpp)
target_include_directories(slungload_heap_guard PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(slungload_heap_guard PRIVATE slungload_warnings)
target_compile_features(slungload_heap_guard PUBLIC cxx_std_17)

# slungload_add_gtest(name SOURCES a.cpp ... [LIBS lib ...] [HEAP_GUARD] [DISCOVER_FILTER f])
# Every suite links the build's instances (src/instances) when they are built; HEAP_GUARD links
# the heap detector; DISCOVER_FILTER is a gtest filter for the tests ctest registers (the
# others are run by a ctest of their own, e.g. the firmware comparison).
# SLUNGLOAD_TEST_OPT: the optimisation of the suites' own units (their oracles, fixtures and the
# small-model instances they make); the code they test from src/instances, the adapters and
# the apps keeps the build type's (-O3 in Release). -O1 compiles them in about 80 % of -O3's
# time (docs/build.md); every suite passes at either level (neither uses fast-math or FMA
# contraction at the baseline x86-64 target). Empty: the build type's level.
set(SLUNGLOAD_TEST_OPT "-O1" CACHE STRING "Optimisation flag of the test suites' own units")

# SLUNGLOAD_TEST_PCH: one precompiled header for every suite (GoogleTest, Eigen, the whole core
# and the fixtures), built once by slungload_test_pch and reused (REUSE_FROM): each suite then
# neither parses these headers nor instantiates what they instantiate themselves again (CMake
# passes clang -fpch-instantiate-templates). test_ilqr_noalloc compiled in 29 s with it against
# 43 s without (docs/build.md). The suites' own definitions (SLUNGLOAD_SOURCE_DIR, ...) are
# used by their .cpp files only, never by a header in the PCH. Not in the packaging build.
option(SLUNGLOAD_TEST_PCH "One precompiled header for the test suites" ON)
if(SLUNGLOAD_TEST_PCH AND NOT SLUNGLOAD_PACKAGE_TESTS_ONLY)
  add_library(slungload_test_pch OBJECT support/pch.cpp)
  target_link_libraries(slungload_test_pch PRIVATE slungload::core slungload_warnings GTest::gtest)
  if(TARGET slungload_instances)
    target_link_libraries(slungload_test_pch PRIVATE slungload_instances)
  endif()
  target_include_directories(slungload_test_pch PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  if(SLUNGLOAD_TEST_OPT)
    target_compile_options(slungload_test_pch PRIVATE ${SLUNGLOAD_TEST_OPT})
  endif()
  target_precompile_headers(slungload_test_pch PRIVATE <gtest/gtest.h> <Eigen/Dense>
    <slungload/slungload.hpp> [["support/fixtures.hpp"]])
endif()

function(slungload_add_gtest name)
  cmake_parse_arguments(T "HEAP_GUARD" "DISCOVER_FILTER" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  if(SLUNGLOAD_TEST_OPT)
    target_compile_options(${name} PRIVATE ${SLUNGLOAD_TEST_OPT})
  endif()
  if(TARGET slungload_test_pch)
    target_precompile_headers(${name} REUSE_FROM slungload_test_pch)
  endif()
  target_link_libraries(${name} PRIVATE slungload::core slungload_warnings GTest::gtest_main ${T_LIBS})
  if(TARGET slungload_instances)
    target_link_libraries(${name} PRIVATE slungload_instances)
  endif()
  if(T_HEAP_GUARD)
    target_link_libraries(${name} PRIVATE slungload_heap_guard)
  endif()
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  if(T_DISCOVER_FILTER)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 TEST_FILTER "${T_DISCOVER_FILTER}")
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120)
  endif()
endfunction()

# One fragment per area, each listing its suites. SLUNGLOAD_PACKAGE_TESTS_ONLY (top level) keeps
# only the packaging checks: the smoke test, the parameter checks and the consumer project
# built against the install.
if(SLUNGLOAD_PACKAGE_TESTS_ONLY)
  slungload_add_gtest(test_params SOURCES test_params.cpp)
  include(${CMAKE_CURRENT_SOURCE_DIR}/consumer.cmake)
  slungload_add_gtest(test_smoke SOURCES test_smoke.cpp)
  return()
endif()
# SLUNGLOAD_SANITIZER_SUBSET (scripts/sanitize.sh) leaves out the suites that are pure
# fixed-size numerics: the model against its oracles (test_model_oracles, test_model_jacobian),
# the DARE on small problems and the linearisation against a zero-order hold (test_dare,
# test_linearization), the float and static-storage instances (test_embedded: StaticStorage,
# no heap at all), the quasi-static reference shape (test_reference_shape), and the header
# checks (compile-only). They allocate nothing, read no file and start no thread; the model,
# Jacobian, DARE and solver code they check runs under the sanitizers in the closed-loop
# suites (test_lqr, test_mpc, test_faults, test_closed_loop, test_ilqr*, the campaign and
# spiral_sim tests), only their oracle harnesses do not. scripts/test.sh runs every one of them.
# The fragments with the heaviest units first: ninja 1.11 starts ready edges in the order
# build.ninja declares them, and a heavy unit declared last (test_embedded, 70 s) ran alone on
# one core at the end of the build.
include(${CMAKE_CURRENT_SOURCE_DIR}/embedded.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/ilqr.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/lqr.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/model.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/core.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/reference.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/closed_loop.cmake)
if(SLUNGLOAD_WITH_SUNDIALS)
  include(${CMAKE_CURRENT_SOURCE_DIR}/sim.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/faults.cmake)  # needs the CVODE plant
  include(${CMAKE_CURRENT_SOURCE_DIR}/robustness.cmake)  # disturbances; the campaign app when built
endif()
if(SLUNGLOAD_WITH_IPOPT)
  include(${CMAKE_CURRENT_SOURCE_DIR}/trim.cmake)
endif()
if(SLUNGLOAD_BUILD_APPS)
  include(${CMAKE_CURRENT_SOURCE_DIR}/apps.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/fuzz/fuzz.cmake)  # fuzz targets and corpus replay
  include(${CMAKE_CURRENT_SOURCE_DIR}/determinism.cmake)  # spiral_sim --no-timing, twice
endif()
include(${CMAKE_CURRENT_SOURCE_DIR}/consumer.cmake)
