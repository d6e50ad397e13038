# charsim_embed_files(OUT_CC NAMESPACE_FN files...): generates a .cc that defines
# `const std::vector<charsim::EmbeddedFile>& charsim::EmbeddedFiles()` holding each file's bytes,
# keyed by its path relative to the source root. Regenerated when a file changes.
function(charsim_embed_files out_cc)
  set(deps)
  foreach(f IN LISTS ARGN)
    list(APPEND deps ${CMAKE_SOURCE_DIR}/${f})
  endforeach()
  string(REPLACE ";" "|" files_arg "${ARGN}")
  add_custom_command(OUTPUT ${out_cc}
    COMMAND ${CMAKE_COMMAND} -DOUT=${out_cc} -DROOT=${CMAKE_SOURCE_DIR} "-DFILES=${files_arg}"
            -P ${CMAKE_SOURCE_DIR}/cmake/EmbedFilesScript.cmake
    DEPENDS ${deps} ${CMAKE_SOURCE_DIR}/cmake/EmbedFilesScript.cmake
    COMMENT "Embedding configs into charsim" VERBATIM)
endfunction()
