# libFuzzer targets (clang only): `make fuzz FUZZ_SECONDS=N` builds them in build-fuzz/ and runs each.
foreach(target bvh keyframe config)
  add_executable(${target}_fuzz ${target}_fuzz.cc)
  target_include_directories(${target}_fuzz PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${target}_fuzz PRIVATE charsim::control)
  target_link_options(${target}_fuzz PRIVATE -fsanitize=fuzzer)
  set_target_properties(${target}_fuzz PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endforeach()
