# core benchmarks: model terms, Jacobians, discrete linearisation, DARE, LQR control step.
slungload_add_bench(bench_core SOURCES bench_core.cpp)
