# core benchmarks
