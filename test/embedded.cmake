# The float and static-storage instantiations on the host, and the Cortex-M7 firmware.
# FirmwareOnCortexM7.* compare the target's output with the host: registered once, by the
# ctest embedded_target_vs_host below (which needs the firmware run), not by discovery.
if(NOT SLUNGLOAD_SANITIZER_SUBSET)  # pure fixed-size numerics (test/CMakeLists.txt)
  slungload_add_gtest(test_embedded HEAP_GUARD DISCOVER_FILTER "-FirmwareOnCortexM7.*"
    SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_embedded.cpp)
  target_compile_definitions(test_embedded PRIVATE
    SLUNGLOAD_FALLBACK_GAIN_IN="${CMAKE_CURRENT_LIST_DIR}/embedded/fallback_gain.hpp"
    SLUNGLOAD_FALLBACK_GAIN_OUT="${CMAKE_CURRENT_BINARY_DIR}/fallback_gain.hpp")
endif()

# scripts/embedded.sh builds the firmware with arm-none-eabi-gcc (its own CMake project,
# test/embedded, configured with cmake/arm-none-eabi.cmake), runs the float and the double
# build under QEMU, checks the link map for heap / exception symbols and writes the report;
# then test_embedded compares the target's trajectory with the host's float run of the same
# program. The tools come from scripts/setup.sh; without them the two tests are not added.
if(TARGET embedded_firmware_build AND TARGET test_embedded)
  # the firmware of this build tree, built by embedded_firmware_build (cmake/firmware_build.cmake)
  set(_fw_dir ${SLUNGLOAD_FIRMWARE_DIR})
  add_test(NAME embedded_firmware COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/embedded.sh)
  set_tests_properties(embedded_firmware PROPERTIES FIXTURES_SETUP firmware_run TIMEOUT 1800
    COST 800 ENVIRONMENT "EMB_JOBS=1;EMB_BUILD_DIR=${_fw_dir}")
  add_test(NAME embedded_target_vs_host
    COMMAND test_embedded --gtest_filter=FirmwareOnCortexM7.*)
  # a skipped check (no firmware output) is reported as skipped, never as a pass
  set_tests_properties(embedded_target_vs_host PROPERTIES FIXTURES_REQUIRED firmware_run
    ENVIRONMENT "SLUNGLOAD_FIRMWARE_OUTPUT=${_fw_dir}" SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]")
elseif(TARGET test_embedded)
  message(WARNING "slungload: arm-none-eabi-g++ or qemu-system-arm not found (bash "
                  "scripts/setup.sh installs them): the Cortex-M7 firmware tests are not added")
endif()
