find_package(GTest REQUIRED)
include(GoogleTest)

# slungload_add_gtest(name SOURCES a.cpp ... [LIBS lib ...])
# NO_EXTERN_TEMPLATES: the test instantiates every template itself instead of linking the
# build's instances (src/instances): for the tests that compile Eigen with their own
# EIGEN_RUNTIME_NO_MALLOC / eigen_assert, whose checks must reach inside the solvers.
function(slungload_add_gtest name)
  cmake_parse_arguments(T "NO_EXTERN_TEMPLATES" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE slungload::core slungload_warnings GTest::gtest_main ${T_LIBS})
  if(NOT T_NO_EXTERN_TEMPLATES)
    target_link_libraries(${name} PRIVATE slungload_instances)
  endif()
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120)
endfunction()

# One fragment per area, each listing its suites. SLUNGLOAD_PACKAGE_TESTS_ONLY (used by the
# colcon build in CI, after the full suite has run) keeps only the packaging checks: the smoke
# test, the parameter checks and the consumer project built against the install.
option(SLUNGLOAD_PACKAGE_TESTS_ONLY "Build only the smoke, params and consumer tests" OFF)
if(SLUNGLOAD_PACKAGE_TESTS_ONLY)
  slungload_add_gtest(test_params SOURCES test_params.cpp)
  include(${CMAKE_CURRENT_SOURCE_DIR}/consumer.cmake)
  slungload_add_gtest(test_smoke SOURCES test_smoke.cpp)
  return()
endif()
include(${CMAKE_CURRENT_SOURCE_DIR}/core.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/model.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/lqr.cmake)
include(${CMAKE_CURRENT_SOURCE_DIR}/ilqr.cmake)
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
include(${CMAKE_CURRENT_SOURCE_DIR}/embedded.cmake)
