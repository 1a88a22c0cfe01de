"""graspopt benchmarks: micro-benchmarks (``python -m benchmarks.bench_*``) and method studies."""
