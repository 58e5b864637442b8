# The build's own instances of the heaviest core templates, compiled once (never installed,
# never exported: consumers of slungload::core instantiate what they use, as before).
#
# Why: a unit that flies the MPC instantiated the whole replan path (the iLQR's passes, the
# model's linearisation, the DARE of the fallback LQR) for itself: a test TU that calls
# Mpc::control and design_lqr compiled in ~17 min of gcc -O2 on the loaded 2-core machine
# against ~1.3 min without them. Every target that links slungload_instances gets
# SLUNGLOAD_EXTERN_TEMPLATES, and the headers then declare these instances extern; their heavy
# members are defined out of their classes (not inline), so the compiler neither instantiates
# nor inlines them there. One file per instance, so that the pieces build in parallel.
add_library(slungload_instances STATIC model.cpp dare.cpp ilqr.cpp mpc.cpp)
target_link_libraries(slungload_instances PUBLIC slungload::core PRIVATE slungload_warnings)
target_compile_definitions(slungload_instances PUBLIC SLUNGLOAD_EXTERN_TEMPLATES)
