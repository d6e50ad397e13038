# charsim::model: skeleton, posture, motion, rotations, kinematics, BVH and keyframe I/O.
# Depends on Eigen, yaml-cpp, fmt and nlohmann-json (glTF) only (no MuJoCo, no GLFW).
set(CHARSIM_EMBEDDED
  configs/defaults.yaml
  configs/characters/default.yaml
  configs/skeletons/human.yaml
  configs/motions/stand.yaml
  configs/motions/squat.yaml
  configs/motions/wave.yaml
  configs/motions/walk.yaml)
charsim_embed_files(${CMAKE_CURRENT_BINARY_DIR}/embedded_files.cc ${CHARSIM_EMBEDDED})

configure_file(version.h.in ${PROJECT_BINARY_DIR}/generated/model/version.h @ONLY)
add_library(charsim_model
  bvh.cc clip.cc config.cc embedded.cc error.cc file_util.cc keyframe_io.cc kinematics.cc motion.cc skin.cc gltf.cc assimp_io.cc
  rotation.cc skeleton.cc yaml_util.cc ${CMAKE_CURRENT_BINARY_DIR}/embedded_files.cc)
add_library(charsim::model ALIAS charsim_model)
set_target_properties(charsim_model PROPERTIES EXPORT_NAME model OUTPUT_NAME charsim_model)
target_include_directories(charsim_model PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<BUILD_INTERFACE:${PROJECT_BINARY_DIR}/generated>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/charsim>)
target_link_libraries(charsim_model PUBLIC Eigen3::Eigen yaml-cpp PRIVATE fmt::fmt nlohmann_json::nlohmann_json)
# FBX, Collada and other formats through Assimp (Debian's libassimp-dev), when present (found by
# the top-level CMakeLists.txt, so that tests see the target too).
if(assimp_FOUND AND CHARSIM_WITH_ASSIMP)
  target_link_libraries(charsim_model PRIVATE assimp::assimp)
  target_compile_definitions(charsim_model PRIVATE CHARSIM_HAVE_ASSIMP=1)
  message(STATUS "charsim: Assimp ${assimp_VERSION}: FBX/Collada import on")
  set(CHARSIM_MODEL_ASSIMP ON PARENT_SCOPE)
else()
  message(STATUS "charsim: FBX/Collada import off (Assimp not found or CHARSIM_WITH_ASSIMP=OFF)")
endif()
install(TARGETS charsim_model EXPORT charsimTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES ${PROJECT_BINARY_DIR}/generated/model/version.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/charsim/model)
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/charsim/model
  FILES_MATCHING PATTERN "*.h")
