slungload_add_gtest(test_smoke SOURCES test_smoke.cpp)

if(NOT SLUNGLOAD_SANITIZER_SUBSET)
# Every core header compiles on its own, with the embedded flags (no exceptions, no RTTI):
# one translation unit per header, built as part of the tests.
# The core's layers (include/slungload/<layer>/); sim/ and trim/ are the adapters' headers
# (they need SUNDIALS / Ipopt) and are compiled by their own targets.
set(_core_layers linalg model solvers control reference closed_loop)
set(_globs ${PROJECT_SOURCE_DIR}/include/slungload/slungload.hpp)
foreach(l ${_core_layers})
  list(APPEND _globs ${PROJECT_SOURCE_DIR}/include/slungload/${l}/*.hpp)
endforeach()
file(GLOB SLUNGLOAD_CORE_HEADERS RELATIVE ${PROJECT_SOURCE_DIR}/include ${_globs})
set(_hdr_sources "")
foreach(h ${SLUNGLOAD_CORE_HEADERS})
  string(REPLACE "/" "_" _name ${h})
  set(_src ${CMAKE_CURRENT_BINARY_DIR}/header_check/${_name}.cpp)
  file(CONFIGURE OUTPUT ${_src} CONTENT "#include <${h}>\n#include <${h}>  // include guard\n")
  list(APPEND _hdr_sources ${_src})
endforeach()
add_library(core_header_check OBJECT ${_hdr_sources})
target_link_libraries(core_header_check PRIVATE slungload::core slungload_warnings)
if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(core_header_check PRIVATE -fno-exceptions -fno-rtti -O0)
endif()
endif()
