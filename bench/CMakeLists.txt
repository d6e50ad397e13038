# Benchmarks (Google Benchmark): BVH parse throughput, forward kinematics, tracking overhead.
find_package(benchmark REQUIRED)
add_executable(charsim_bench charsim_bench.cc)
target_link_libraries(charsim_bench PRIVATE charsim::control benchmark::benchmark fmt::fmt)
target_compile_definitions(charsim_bench PRIVATE CHARSIM_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared")
set_target_properties(charsim_bench PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
