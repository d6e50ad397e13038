# charsim::viewer (not installed: the CLI's own; consumers link charsim::control): the only place that links GLFW and OpenGL. Draws the simulated body beside its
# reference with MuJoCo's mjv_/mjr_ functions, in a window (GLFW) or headless (EGL, Mesa).
find_package(glfw3 3.3 REQUIRED)
find_package(OpenGL REQUIRED COMPONENTS OpenGL EGL)
find_package(PNG REQUIRED)
add_library(charsim_viewer playback.cc scene.cc skin_draw.cc image.cc offscreen.cc render.cc window.cc)
add_library(charsim::viewer ALIAS charsim_viewer)
set_target_properties(charsim_viewer PROPERTIES EXPORT_NAME viewer OUTPUT_NAME charsim_viewer)
target_link_libraries(charsim_viewer PUBLIC charsim::control PRIVATE glfw OpenGL::OpenGL OpenGL::EGL PNG::PNG fmt::fmt)
