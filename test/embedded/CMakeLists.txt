# Bare-metal Cortex-M7 firmware test for QEMU mps2-an500 (standalone project).
#   cmake -S test/embedded -B build/embedded -G Ninja -DCMAKE_BUILD_TYPE=Release \
#         -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake
#   qemu-system-arm -M mps2-an500 -nographic -semihosting -icount shift=0 \
#         -kernel build/embedded/slungload_firmware.elf
# scripts/embedded.sh builds it, runs it, checks the link for heap and exception symbols and
# writes build/embedded/embedded_report.json.
cmake_minimum_required(VERSION 3.16)

# Default toolchain; a relative -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake (CMake resolves
# it against the build and source dirs only) is also taken relative to the repository root.
get_filename_component(_repo_root "${CMAKE_CURRENT_SOURCE_DIR}/../.." ABSOLUTE)
if(NOT CMAKE_TOOLCHAIN_FILE)
  set(CMAKE_TOOLCHAIN_FILE "${_repo_root}/cmake/arm-none-eabi.cmake"
      CACHE FILEPATH "ARM cross toolchain")
elseif(NOT IS_ABSOLUTE "${CMAKE_TOOLCHAIN_FILE}" AND EXISTS "${_repo_root}/${CMAKE_TOOLCHAIN_FILE}"
       AND NOT EXISTS "${CMAKE_BINARY_DIR}/${CMAKE_TOOLCHAIN_FILE}"
       AND NOT EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/${CMAKE_TOOLCHAIN_FILE}")
  set(CMAKE_TOOLCHAIN_FILE "${_repo_root}/${CMAKE_TOOLCHAIN_FILE}"
      CACHE FILEPATH "ARM cross toolchain" FORCE)
endif()

project(slungload_firmware LANGUAGES C CXX)

if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "GNU" OR NOT CMAKE_CXX_COMPILER MATCHES "arm-none-eabi")
  message(FATAL_ERROR "test/embedded must be configured with cmake/arm-none-eabi.cmake "
                      "(got ${CMAKE_CXX_COMPILER})")
endif()

if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# The optimisation level is pinned by the target options below (-O2), not by the build type:
# drop CMake's Release "-O3 -DNDEBUG" so the command lines are unambiguous.
foreach(_lang C CXX)
  set(CMAKE_${_lang}_FLAGS_RELEASE "")
  set(CMAKE_${_lang}_FLAGS_RELWITHDEBINFO "-g")
  set(CMAKE_${_lang}_FLAGS_DEBUG "-g")
endforeach()

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_C_STANDARD 11)

# Eigen is header-only and target-neutral: take the host headers. No find_package(Eigen3): the
# host package config is not meant for a cross build (and the toolchain file restricts package
# search to the target root).
find_path(SLUNGLOAD_EIGEN3_INCLUDE_DIR NAMES signature_of_eigen3_matrix_library
  HINTS /usr/include/eigen3 PATH_SUFFIXES eigen3 NO_CMAKE_FIND_ROOT_PATH REQUIRED)

set(_linker_script ${CMAKE_CURRENT_SOURCE_DIR}/mps2_an500.ld)

# Firmware horizon (knots) and knot period (ms) of the MPC: firmware_program.hpp.
set(SLUNGLOAD_FW_HORIZON 25 CACHE STRING "MPC knots of the firmware")
set(SLUNGLOAD_FW_KNOT_MS 40 CACHE STRING "MPC knot period of the firmware [ms]")
# the graded grid: the first FINE_KNOTS knots of KNOT_MS, the rest of COARSE_MS (0: uniform)
set(SLUNGLOAD_FW_FINE_KNOTS 15 CACHE STRING "MPC knots of the firmware's fine period (0: uniform)")
set(SLUNGLOAD_FW_COARSE_MS 80 CACHE STRING "MPC coarse knot period of the firmware [ms]")
option(SLUNGLOAD_FW_CONSTRAINTS
  "the plans' rope-tension floor and the feedback's tension guard (OFF: only to measure their cost)" ON)
if(SLUNGLOAD_FW_CONSTRAINTS)
  set(_fw_constraints 1)
else()
  set(_fw_constraints 0)
endif()

# slungload_firmware_target(<name> <scalar>): the firmware program in that scalar.
function(slungload_firmware_target name scalar)
  add_executable(${name} startup.c platform.cpp firmware_main.cpp)
  set_target_properties(${name} PROPERTIES SUFFIX ".elf"
    LINK_DEPENDS ${_linker_script})

  target_include_directories(${name} PRIVATE
    ${CMAKE_CURRENT_SOURCE_DIR}
    ${_repo_root}/include)
  target_include_directories(${name} SYSTEM PRIVATE ${SLUNGLOAD_EIGEN3_INCLUDE_DIR})

  target_compile_definitions(${name} PRIVATE
    EIGEN_NO_MALLOC  # runtime assert only (and off with NDEBUG); the link is the real proof
    # every fixed-size product coefficient-based: Eigen's blocked GEMM kernel (chosen above
    # 20 = rows + cols + depth) keeps a heap path for its blocking buffers, which must not link
    EIGEN_GEMM_TO_COEFFBASED_THRESHOLD=100000
    NDEBUG)
  target_compile_options(${name} PRIVATE
    -O2 -Wall -Wextra
    # newlib-nano's headers (its newlib.h configuration), matching libc_nano at link time.
    --specs=nano.specs)

  target_link_options(${name} PRIVATE
    -T${_linker_script}
    --specs=nano.specs         # -lc below means libc_nano (small memcpy/memset, no stdio used)
    -nostartfiles              # our startup.c replaces crt0/crti/crtn
    -nodefaultlibs             # no implicit -lstdc++/-lsupc++/-lc/-lnosys: only the libs below
    -Wl,-Map=${CMAKE_CURRENT_BINARY_DIR}/${name}.map
    -Wl,--print-memory-usage
    -Wl,--cref                 # cross-reference table in the map: who pulled each symbol in
    -Wl,--no-warn-rwx-segments)

  # libm (sinf/cosf...), libc (memcpy/memset and libm's helpers), libgcc (64-bit division, ...).
  # Deliberately no libstdc++/libsupc++ (operator new/delete, exceptions) and no syscall implementations (no nosys):
  # anything that needs the heap or a syscall fails to link.
  target_link_libraries(${name} PRIVATE -Wl,--start-group m c gcc -Wl,--end-group)
  target_compile_definitions(${name} PRIVATE SLUNGLOAD_FW_SCALAR=${scalar}
    SLUNGLOAD_FW_HORIZON=${SLUNGLOAD_FW_HORIZON} SLUNGLOAD_FW_KNOT_MS=${SLUNGLOAD_FW_KNOT_MS}
    SLUNGLOAD_FW_FINE_KNOTS=${SLUNGLOAD_FW_FINE_KNOTS} SLUNGLOAD_FW_COARSE_MS=${SLUNGLOAD_FW_COARSE_MS}
    SLUNGLOAD_FW_CONSTRAINTS=${_fw_constraints})
endfunction()

# The firmware (float: its sizes are the report's) and the same program in double (the
# comparison of tracking error, float against double, on the same instruction set).
slungload_firmware_target(slungload_firmware float)
slungload_firmware_target(slungload_firmware_double double)
