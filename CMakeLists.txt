cmake_minimum_required(VERSION 3.25)
project(charsim VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(CHARSIM_BUILD_TESTS "Build the GoogleTest suite" ON)
option(CHARSIM_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(CHARSIM_BUILD_SIM "Build sim/, control/ and the track job (needs MuJoCo)" ON)
option(CHARSIM_BUILD_VIEWER "Build viewer/ and the view and render commands (needs GLFW, EGL, libpng)" ON)
option(CHARSIM_WITH_ASSIMP "Read FBX and Collada motions through Assimp when it is installed" ON)
option(CHARSIM_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(CHARSIM_BUILD_FUZZ "Build the libFuzzer targets (clang)" OFF)
message(STATUS "charsim ${PROJECT_VERSION}: build type ${CMAKE_BUILD_TYPE}, tests ${CHARSIM_BUILD_TESTS}, "
               "bench ${CHARSIM_BUILD_BENCH}, sim ${CHARSIM_BUILD_SIM}, sanitize ${CHARSIM_SANITIZE}")

add_compile_options(-Wall -Wextra)
if(CHARSIM_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(CHARSIM_BUILD_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)
if(CHARSIM_BUILD_SIM)
  find_package(mujoco 2.2.2 EXACT REQUIRED)
endif()

include(GNUInstallDirs)
include(cmake/EmbedFiles.cmake)

add_subdirectory(model)
if(CHARSIM_BUILD_SIM)
  add_subdirectory(sim)
  add_subdirectory(control)
  if(CHARSIM_BUILD_VIEWER)
    add_subdirectory(viewer)
  endif()
endif()
add_subdirectory(app)

if(CHARSIM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CHARSIM_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(CHARSIM_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# Package config so that another project can find_package(charsim) and link charsim::model.
include(CMakePackageConfigHelpers)
install(EXPORT charsimTargets NAMESPACE charsim:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/charsim)
configure_package_config_file(cmake/charsimConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/charsimConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/charsim)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/charsimConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/charsimConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/charsimConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/charsim)
