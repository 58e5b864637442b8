# The Cortex-M7 firmware's cross build (scripts/embedded.sh --build-only: test/embedded with
# arm-none-eabi-gcc, one job) as a target of the host build, so that it compiles beside the
# host's units and the ctest embedded_firmware (test/embedded.cmake) only runs QEMU.
# Included from the top-level CMakeLists.txt before any other target: ninja 1.11 starts the
# edges that are ready in the order build.ninja declares them, and declared in test/ this one
# started last and ran alone on one core for a minute.
# Sets SLUNGLOAD_FIRMWARE_DIR (the firmware of this build tree, never a build/embedded another
# build may have left). Without the ARM toolchain or QEMU (bash scripts/setup.sh installs
# them) it defines nothing and test/embedded.cmake warns.
find_program(SLUNGLOAD_ARM_GXX arm-none-eabi-g++)
find_program(SLUNGLOAD_QEMU_ARM qemu-system-arm)
if(SLUNGLOAD_ARM_GXX AND SLUNGLOAD_QEMU_ARM)
  set(SLUNGLOAD_FIRMWARE_DIR ${CMAKE_BINARY_DIR}/embedded)
  add_custom_target(embedded_firmware_build ALL
    COMMAND ${CMAKE_COMMAND} -E env EMB_JOBS=1 EMB_BUILD_DIR=${SLUNGLOAD_FIRMWARE_DIR}
            bash ${PROJECT_SOURCE_DIR}/scripts/embedded.sh --build-only
    COMMENT "Cortex-M7 firmware (arm-none-eabi-gcc, scripts/embedded.sh --build-only)" VERBATIM)
endif()
