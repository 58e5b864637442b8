cmake_minimum_required(VERSION 3.16)
project(slungload VERSION 0.1.0 LANGUAGES CXX)

option(SLUNGLOAD_WITH_SUNDIALS "Build slungload::sim, the CVODE plant (needs SUNDIALS)" ON)
option(SLUNGLOAD_WITH_IPOPT "Build slungload::trim, the Ipopt trim solver (needs Ipopt)" ON)
option(SLUNGLOAD_BUILD_TESTS "Build the GoogleTest suites" ON)
option(SLUNGLOAD_BUILD_APPS "Build spiral_sim and model_eval (need CLI11, nlohmann_json, tomlplusplus)" ON)
option(SLUNGLOAD_BUILD_BENCH "Build the Google Benchmark suite" OFF)
option(SLUNGLOAD_WERROR "Treat warnings as errors in the project's own targets" OFF)
option(SLUNGLOAD_NATIVE "Compile the project's own targets with -march=native (benchmarks)" OFF)
# libFuzzer binaries of test/fuzz (clang only; scripts/fuzz.sh builds them in the sanitizer
# build). Without it the fuzz targets still build as corpus-replay tests.
option(SLUNGLOAD_FUZZ "Build the libFuzzer targets of test/fuzz (clang only)" OFF)
if(SLUNGLOAD_FUZZ AND NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "SLUNGLOAD_FUZZ=ON needs clang (e.g. CXX=clang++-14), not ${CMAKE_CXX_COMPILER_ID}")
endif()

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)

# --- core: header-only, Eigen only ---------------------------------------------------------
add_library(slungload_core INTERFACE)
add_library(slungload::core ALIAS slungload_core)
set_target_properties(slungload_core PROPERTIES EXPORT_NAME core)
target_include_directories(slungload_core INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(slungload_core INTERFACE Eigen3::Eigen)
target_compile_features(slungload_core INTERFACE cxx_std_17)

# Warning set for the project's own targets only (never exported to consumers).
add_library(slungload_warnings INTERFACE)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(slungload_warnings INTERFACE
    -Wall -Wextra -Wpedantic -Wshadow -Wconversion $<$<BOOL:${SLUNGLOAD_WERROR}>:-Werror>)
  if(SLUNGLOAD_NATIVE)
    # The hardware's vector units for the project's own targets (never exported). GCC 12.0-12.2
    # warns inside its own AVX-512 headers (bug 105593): silence that pair under -march=native.
    target_compile_options(slungload_warnings INTERFACE -march=native
      $<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized -Wno-uninitialized>)
  endif()
endif()

set(SLUNGLOAD_EXPORT_TARGETS slungload_core)

# The build's own instances of the heaviest core templates (src/instances: why), for the
# tests, apps and benchmarks; never installed.
# SLUNGLOAD_PACKAGE_TESTS_ONLY (the colcon build in CI, after the full suite has run) keeps only
# the packaging checks (smoke, params, the consumer project), which need no instances.
option(SLUNGLOAD_PACKAGE_TESTS_ONLY "Build only the smoke, params and consumer tests" OFF)
# SLUNGLOAD_SANITIZER_SUBSET (scripts/sanitize.sh): leave out of the build the pure fixed-size
# numeric suites and the header checks (test/CMakeLists.txt says which and why).
option(SLUNGLOAD_SANITIZER_SUBSET "Leave the pure fixed-size numeric suites out (sanitizer build)" OFF)
# The firmware's cross build first (cmake/firmware_build.cmake says why).
if(SLUNGLOAD_BUILD_TESTS AND NOT SLUNGLOAD_PACKAGE_TESTS_ONLY AND NOT SLUNGLOAD_SANITIZER_SUBSET)
  include(cmake/firmware_build.cmake)
endif()
if((SLUNGLOAD_BUILD_TESTS AND NOT SLUNGLOAD_PACKAGE_TESTS_ONLY) OR SLUNGLOAD_BUILD_APPS OR
   SLUNGLOAD_BUILD_BENCH)
  add_subdirectory(src/instances)
endif()

if(SLUNGLOAD_WITH_SUNDIALS)
  find_package(SUNDIALS 6.4 REQUIRED COMPONENTS cvode nvecserial sunmatrixdense sunlinsoldense)
  add_subdirectory(src/sim)
  list(APPEND SLUNGLOAD_EXPORT_TARGETS slungload_sim)
endif()

if(SLUNGLOAD_WITH_IPOPT)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
  add_subdirectory(src/trim)
  list(APPEND SLUNGLOAD_EXPORT_TARGETS slungload_trim)
endif()

if(SLUNGLOAD_BUILD_APPS)
  find_package(CLI11 CONFIG REQUIRED)
  find_package(nlohmann_json 3.11 REQUIRED)
  find_package(tomlplusplus REQUIRED)
  add_subdirectory(src/io)
  add_subdirectory(apps)
endif()

if(SLUNGLOAD_BUILD_TESTS)
  enable_testing()
  add_subdirectory(test)
endif()

if(SLUNGLOAD_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# --- install and package export --------------------------------------------------------------
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(TARGETS ${SLUNGLOAD_EXPORT_TARGETS} EXPORT slungloadTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
set(SLUNGLOAD_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/slungload)
install(EXPORT slungloadTargets NAMESPACE slungload:: DESTINATION ${SLUNGLOAD_CMAKE_DIR})
configure_package_config_file(cmake/slungloadConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/slungloadConfig.cmake INSTALL_DESTINATION ${SLUNGLOAD_CMAKE_DIR})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/slungloadConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/slungloadConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/slungloadConfigVersion.cmake DESTINATION ${SLUNGLOAD_CMAKE_DIR})
