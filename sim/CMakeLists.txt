# charsim::sim: compiling skeletons to MuJoCo, stepping, recording. Depends on model/ and MuJoCo.
add_library(charsim_sim belt.cc character.cc compile.cc plausibility.cc roles.cc)
add_library(charsim::sim ALIAS charsim_sim)
set_target_properties(charsim_sim PROPERTIES EXPORT_NAME sim OUTPUT_NAME charsim_sim)
target_link_libraries(charsim_sim PUBLIC charsim::model mujoco::mujoco PRIVATE fmt::fmt)
install(TARGETS charsim_sim EXPORT charsimTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/charsim/sim FILES_MATCHING PATTERN "*.h")
