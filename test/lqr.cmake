# lqr suites: the DARE on small problems against closed forms and fixed-point sweeps, the
# slung-load LQR at the hover trim, and the linearisation contract (continuous and discrete
# Jacobians against central differences, the discrete gains against a zero-order hold).
slungload_add_gtest(test_dare SOURCES test_dare.cpp)
slungload_add_gtest(test_lqr NO_EXTERN_TEMPLATES SOURCES test_lqr.cpp)
slungload_add_gtest(test_linearization SOURCES test_linearization.cpp)
