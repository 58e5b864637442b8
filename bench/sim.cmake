# plant benchmarks
slungload_add_bench(bench_plant SOURCES bench_plant.cpp LIBS slungload::sim)
