find_package(GTest REQUIRED)
include(GoogleTest)

add_library(charsim_test_support STATIC test_support.cc)
target_include_directories(charsim_test_support PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(charsim_test_support PUBLIC charsim::model GTest::gtest fmt::fmt)
target_compile_definitions(charsim_test_support PUBLIC
  CHARSIM_SHARED_DIR="${PROJECT_SOURCE_DIR}/../shared"
  CHARSIM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  CHARSIM_BINARY="$<TARGET_FILE:charsim>")
if(CHARSIM_SANITIZE)
  target_compile_definitions(charsim_test_support PUBLIC CHARSIM_TEST_SANITIZED=1)
endif()

function(charsim_test name label)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE charsim_test_support GTest::gtest_main ${CHARSIM_TEST_LIBS})
  gtest_discover_tests(${name} PROPERTIES LABELS ${label} DISCOVERY_TIMEOUT 60)
endfunction()

charsim_test(model_tests unit
  model/rotation_test.cc model/bvh_test.cc model/kinematics_test.cc model/motion_test.cc
  model/keyframe_test.cc model/config_test.cc model/shared_data_test.cc model/skin_test.cc)
if(CHARSIM_MODEL_ASSIMP)
  target_link_libraries(model_tests PRIVATE assimp::assimp)
  target_compile_definitions(model_tests PRIVATE CHARSIM_TEST_ASSIMP=1)
endif()
if(CHARSIM_BUILD_SIM)
  add_library(charsim_sim_test_support STATIC sim_test_support.cc)
  target_link_libraries(charsim_sim_test_support PUBLIC charsim_test_support charsim::sim)
  set(CHARSIM_TEST_LIBS charsim::control charsim_sim_test_support)
  charsim_test(sim_tests integration sim/compile_test.cc sim/belt_test.cc sim/plausibility_test.cc)
  charsim_test(control_tests integration control/track_test.cc control/sampling_test.cc control/contact_id_test.cc)
  add_dependencies(control_tests charsim)
  if(CHARSIM_BUILD_VIEWER)
    set(CHARSIM_TEST_LIBS charsim_viewer)
    charsim_test(viewer_tests integration viewer/render_test.cc)
    add_dependencies(viewer_tests charsim)
  endif()
endif()
charsim_test(app_tests integration app/cli_test.cc app/interop_test.cc app/experiment_test.cc app/errors_test.cc)
add_dependencies(app_tests charsim)
# Experiment.ShippedFilesLoad loads configs/experiments through the app library itself.
target_link_libraries(app_tests PRIVATE charsim_app)

# make install gives a package that another project finds with find_package(charsim).
# A sanitized build installs sanitized static libraries: the consumer must link the runtimes too.
set(CHARSIM_CONSUMER_FLAGS "")
if(CHARSIM_SANITIZE)
  set(CHARSIM_CONSUMER_FLAGS "-fsanitize=address,undefined")
endif()
add_test(NAME Install.FindPackageAndLinkModel
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/check_install.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} "${CHARSIM_CONSUMER_FLAGS}")
set_tests_properties(Install.FindPackageAndLinkModel PROPERTIES LABELS integration TIMEOUT 300)
