# CMake toolchain file: bare-metal Cortex-M7 (FPv5, double-precision FPU) with Debian's
# gcc-arm-none-eabi 12.2 + newlib. Used by test/embedded (the QEMU mps2-an500 firmware test):
#   cmake -S test/embedded -B build/embedded -G Ninja \
#         -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake -DCMAKE_BUILD_TYPE=Release

# No operating system: CMake must not assume a host-like platform (shared libs, rpaths, ...).
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR arm)

set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_CXX_COMPILER arm-none-eabi-g++)
set(CMAKE_ASM_COMPILER arm-none-eabi-gcc)
# Tools used by scripts and custom commands (nm/size/objdump are found next to the compiler).
set(CMAKE_OBJCOPY arm-none-eabi-objcopy CACHE FILEPATH "objcopy for the target")
set(CMAKE_SIZE arm-none-eabi-size CACHE FILEPATH "size for the target")

# CMake's compiler checks would try to link a test executable, which cannot work without
# our startup code and linker script: compile the checks into a static library instead.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

# Find-root-path modes:
#  - programs (cmake, ninja, python, ...) are host tools: never look in the target root;
#  - libraries and CMake packages must be target ones: only under the target root, so a host
#    x86 library or a host package config (e.g. Eigen3Config.cmake with host assumptions) is
#    never picked up by accident;
#  - headers: BOTH, because header-only host headers (Eigen in /usr/include/eigen3) are
#    target-neutral and test/embedded finds them with find_path().
set(CMAKE_FIND_ROOT_PATH /usr/lib/arm-none-eabi)
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE BOTH)

# Target flags, shared by C, C++ and the link (the multilib selection happens at link time too:
# the same -mcpu/-mfpu/-mfloat-abi picks newlib/libgcc from thumb/v7e-m+dp/hard).
#   -mcpu=cortex-m7      : the core QEMU's mps2-an500 emulates (ARMv7E-M, DSP extension);
#   -mfpu=fpv5-d16       : Cortex-M7 FPU with double precision (FPv5, 16 D registers);
#   -mfloat-abi=hard     : pass floats in FPU registers and use FPU instructions (needs the FPU
#                          enabled by the startup code: CPACR |= 0xF << 20);
#   -mthumb              : M-profile cores only execute Thumb(-2) code;
#   -ffunction-sections
#   -fdata-sections      : one section per function/object so --gc-sections can drop every
#                          unused one (Eigen and libm bring much more than the firmware uses);
#   -fno-math-errno      : math functions need not set errno, so sqrtf becomes the single
#                          vsqrt.f32 instruction instead of a libm call with an errno path.
set(_slungload_arm_target_flags
  "-mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard -mthumb -ffunction-sections -fdata-sections -fno-math-errno")

# C++-only flags:
#   -fno-exceptions          : no unwinder, no __cxa_throw/__cxa_allocate_exception (which
#                              would need the heap); Eigen and libstdc++ headers support it;
#   -fno-rtti                : no typeinfo objects, so vtables do not reference libsupc++'s
#                              __class_type_info vtables (and dynamic_cast/typeid are unused);
#   -fno-threadsafe-statics  : function-local statics (Eigen's cache-size statics) are not
#                              guarded by __cxa_guard_acquire/release (single thread, no RTOS);
#   -fno-use-cxa-atexit      : destructors of global objects go to .fini_array (never run on
#                              bare metal) instead of being registered with __cxa_atexit /
#                              __aeabi_atexit (which need __dso_handle and libsupc++/libc).
#                              Function-local statics with a non-trivial destructor still call
#                              libc's atexit() (newlib-nano: a static table, no heap).
set(_slungload_arm_cxx_flags
  "-fno-exceptions -fno-rtti -fno-threadsafe-statics -fno-use-cxa-atexit")

set(CMAKE_C_FLAGS_INIT "${_slungload_arm_target_flags}")
set(CMAKE_CXX_FLAGS_INIT "${_slungload_arm_target_flags} ${_slungload_arm_cxx_flags}")
set(CMAKE_ASM_FLAGS_INIT "${_slungload_arm_target_flags}")
# Link: drop every unreferenced input section (works with -ffunction-sections/-fdata-sections).
set(CMAKE_EXE_LINKER_FLAGS_INIT "-Wl,--gc-sections")

