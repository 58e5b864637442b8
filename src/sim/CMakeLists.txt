# slungload::sim — CVODE plant (owned by the sim work)
# SUNDIALS is found at top level (find_package(SUNDIALS 6.4 ... COMPONENTS cvode nvecserial
# sunmatrixdense sunlinsoldense)). The fixed-point nonlinear solver object ships inside
# libsundials_cvode, so no extra component is needed for it.
add_library(slungload_sim cvode_plant.cpp)
add_library(slungload::sim ALIAS slungload_sim)
set_target_properties(slungload_sim PROPERTIES EXPORT_NAME sim POSITION_INDEPENDENT_CODE ON)
# Headers live in include/slungload/sim and reach consumers through the core's include dirs.
target_link_libraries(slungload_sim
  PUBLIC slungload::core
  PRIVATE SUNDIALS::cvode SUNDIALS::nvecserial SUNDIALS::sunmatrixdense SUNDIALS::sunlinsoldense
          $<BUILD_INTERFACE:slungload_warnings>)  # warnings: never exported
target_compile_features(slungload_sim PUBLIC cxx_std_17)
