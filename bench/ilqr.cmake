# iLQR benchmarks: building blocks (linearize, Riccati step, box QP), backward pass per knot
# with and without linearisation, one iteration at 1,000 / 40,000 knots, the 40 s spiral.
slungload_add_bench(bench_ilqr SOURCES ${CMAKE_CURRENT_LIST_DIR}/bench_ilqr.cpp)
# MPC: one replan (100 knots, one real-time iteration) inside a closed loop on the spiral.
slungload_add_bench(bench_mpc SOURCES ${CMAKE_CURRENT_LIST_DIR}/bench_mpc.cpp)
# and the feedback call alone, with the replanner on a std::thread beside it
find_package(Threads REQUIRED)
target_link_libraries(bench_mpc PRIVATE Threads::Threads)
