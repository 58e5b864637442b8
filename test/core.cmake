slungload_add_gtest(test_smoke SOURCES test_smoke.cpp)

# Every core header compiles on its own, with the embedded flags (no exceptions, no RTTI):
# one translation unit per header, built as part of the tests.
file(GLOB SLUNGLOAD_CORE_HEADERS RELATIVE ${PROJECT_SOURCE_DIR}/include
  ${PROJECT_SOURCE_DIR}/include/slungload/*.hpp)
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
