# libFuzzer targets (clang only): `make fuzz FUZZ_SECONDS=N` builds them in build-sanitize/ (the
# `fuzzers` target) and scripts/fuzz.sh runs each one listed in fuzz/targets.txt. This list is
# the only one: a new reader's target goes here (and its seed corpus in fuzz.sh).
set(CHARSIM_FUZZ_TARGETS bvh keyframe config experiment)
add_custom_target(fuzzers)
foreach(target ${CHARSIM_FUZZ_TARGETS})
  add_executable(${target}_fuzz ${target}_fuzz.cc)
  target_include_directories(${target}_fuzz PRIVATE ${PROJECT_SOURCE_DIR})
  # Each links only what its reader needs: the BVH and keyframe targets build with the model
  # library alone (CI's `make fuzz FUZZ_TARGETS="bvh keyframe"` builds nothing else).
  if(target STREQUAL "experiment")
    target_link_libraries(${target}_fuzz PRIVATE charsim_app)
  elseif(target STREQUAL "config")
    target_link_libraries(${target}_fuzz PRIVATE charsim::control)
  else()
    target_link_libraries(${target}_fuzz PRIVATE charsim::model)
  endif()
  target_link_options(${target}_fuzz PRIVATE -fsanitize=fuzzer)
  set_target_properties(${target}_fuzz PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
  add_dependencies(fuzzers ${target}_fuzz)
endforeach()
string(REPLACE ";" "\n" _fuzz_lines "${CHARSIM_FUZZ_TARGETS}")
file(WRITE ${PROJECT_BINARY_DIR}/fuzz/targets.txt "${_fuzz_lines}\n")
