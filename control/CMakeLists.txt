# charsim::control: PD and stable PD tracking of a reference motion. Depends on sim/.
add_library(charsim_control tracker.cc controller.cc contact_id.cc sampling.cc)
add_library(charsim::control ALIAS charsim_control)
set_target_properties(charsim_control PROPERTIES EXPORT_NAME control OUTPUT_NAME charsim_control)
target_link_libraries(charsim_control PUBLIC charsim::sim nlohmann_json::nlohmann_json PRIVATE fmt::fmt Threads::Threads)
install(TARGETS charsim_control EXPORT charsimTargets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/charsim/control FILES_MATCHING PATTERN "*.h")
