# The float and static-storage instantiations on the host, and the Cortex-M7 firmware.
slungload_add_gtest(test_embedded SOURCES ${CMAKE_CURRENT_LIST_DIR}/test_embedded.cpp)

# scripts/embedded.sh builds the firmware with arm-none-eabi-gcc (its own CMake project,
# test/embedded, configured with cmake/arm-none-eabi.cmake), runs the float and the double
# build under QEMU, checks the link map for heap / exception symbols and writes the report;
# then test_embedded compares the target's trajectory with the host's float run of the same
# program. The tools come from scripts/setup.sh; without them the two tests are not added.
find_program(SLUNGLOAD_ARM_GXX arm-none-eabi-g++)
find_program(SLUNGLOAD_QEMU_ARM qemu-system-arm)
if(SLUNGLOAD_ARM_GXX AND SLUNGLOAD_QEMU_ARM)
  add_test(NAME embedded_firmware COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/embedded.sh)
  set_tests_properties(embedded_firmware PROPERTIES FIXTURES_SETUP firmware_run TIMEOUT 1800
    ENVIRONMENT "EMB_JOBS=1")
  add_test(NAME embedded_target_vs_host
    COMMAND test_embedded --gtest_filter=FirmwareOnCortexM7.*)
  set_tests_properties(embedded_target_vs_host PROPERTIES FIXTURES_REQUIRED firmware_run
    ENVIRONMENT "SLUNGLOAD_FIRMWARE_OUTPUT=${PROJECT_SOURCE_DIR}/build/embedded")
else()
  message(WARNING "slungload: arm-none-eabi-g++ or qemu-system-arm not found (bash "
                  "scripts/setup.sh installs them): the Cortex-M7 firmware tests are not added")
endif()
