# slungload::trim — hover trim with Ipopt (owned by the trim work).
# Ipopt stays behind this target: the public header (include/slungload/trim/trim.hpp) does not
# include it, and PkgConfig::IPOPT is linked PRIVATE. The imported target carries the
# pkg-config CFLAGS: /usr/include/coin (as a SYSTEM include, so Ipopt's headers do not trip
# the warning set) and -DHAVE_CSTDDEF, which Ipopt 3.11's IpTypes.hpp needs. The definition is
# added below only if a pkg-config file lacks it.
add_library(slungload_trim
  trim.cpp
  equations.cpp
  ipopt_solver.cpp)
add_library(slungload::trim ALIAS slungload_trim)
set_target_properties(slungload_trim PROPERTIES EXPORT_NAME trim)
# slungload_warnings is build-only: as a static library's PRIVATE dependency it would otherwise
# land in the export set ($<LINK_ONLY:...>), and the warning set is never exported.
target_link_libraries(slungload_trim
  PUBLIC slungload::core
  PRIVATE PkgConfig::IPOPT $<BUILD_INTERFACE:slungload_warnings>)
if(NOT "-DHAVE_CSTDDEF" IN_LIST IPOPT_CFLAGS_OTHER)
  target_compile_definitions(slungload_trim PRIVATE HAVE_CSTDDEF)
endif()
target_compile_features(slungload_trim PUBLIC cxx_std_17)
