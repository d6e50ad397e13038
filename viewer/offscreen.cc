#include "viewer/offscreen.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/gl.h>
#include <fmt/format.h>

#include <cstring>
#include <stdexcept>

namespace charsim::viewer {

struct OffscreenContext::Impl {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  EGLSurface surface = EGL_NO_SURFACE;
};

namespace {

[[noreturn]] void Fail(const char* what) {
  throw std::runtime_error(fmt::format("headless OpenGL: {} failed (EGL error 0x{:x}); charsim render needs Mesa's EGL "
                                       "(libegl1, libegl-mesa0, libgl1-mesa-dri)",
                                       what, eglGetError()));
}

bool HasExtension(const char* list, const char* name) {
  if (!list) return false;
  const size_t n = std::strlen(name);
  for (const char* p = list; (p = std::strstr(p, name)) != nullptr; p += n) {
    if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return true;
  }
  return false;
}

}  // namespace

OffscreenContext::OffscreenContext() : impl_(std::make_unique<Impl>()) {
  // Prefer Mesa's surfaceless platform: it needs neither a display nor a GPU device node.
  const char* client_ext = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  if (HasExtension(client_ext, "EGL_MESA_platform_surfaceless")) {
    auto get_platform_display = reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
    if (get_platform_display) impl_->display = get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr);
  }
  if (impl_->display == EGL_NO_DISPLAY) impl_->display = eglGetDisplay(EGL_DEFAULT_DISPLAY);
  if (impl_->display == EGL_NO_DISPLAY) Fail("eglGetDisplay");
  EGLint major = 0, minor = 0;
  if (eglInitialize(impl_->display, &major, &minor) != EGL_TRUE) Fail("eglInitialize");
  const EGLint config_attribs[] = {EGL_RED_SIZE, 8, EGL_GREEN_SIZE, 8, EGL_BLUE_SIZE, 8, EGL_ALPHA_SIZE, 8, EGL_DEPTH_SIZE, 24,
                                   EGL_STENCIL_SIZE, 8, EGL_SURFACE_TYPE, EGL_PBUFFER_BIT, EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
  EGLConfig config;
  EGLint n = 0;
  if (eglChooseConfig(impl_->display, config_attribs, &config, 1, &n) != EGL_TRUE || n < 1) Fail("eglChooseConfig");
  if (eglBindAPI(EGL_OPENGL_API) != EGL_TRUE) Fail("eglBindAPI(OpenGL)");
  impl_->context = eglCreateContext(impl_->display, config, EGL_NO_CONTEXT, nullptr);
  if (impl_->context == EGL_NO_CONTEXT) Fail("eglCreateContext");
  // MuJoCo renders into its own framebuffer object; a 1x1 pbuffer makes the context current
  // where surfaceless contexts are not supported.
  const EGLint pbuffer_attribs[] = {EGL_WIDTH, 1, EGL_HEIGHT, 1, EGL_NONE};
  impl_->surface = eglCreatePbufferSurface(impl_->display, config, pbuffer_attribs);
  if (impl_->surface == EGL_NO_SURFACE) Fail("eglCreatePbufferSurface");
  if (eglMakeCurrent(impl_->display, impl_->surface, impl_->surface, impl_->context) != EGL_TRUE) Fail("eglMakeCurrent");
  const char* vendor = eglQueryString(impl_->display, EGL_VENDOR);
  const GLubyte* renderer = glGetString(GL_RENDERER);
  description_ = fmt::format("EGL {}.{} ({}), {}", major, minor, vendor ? vendor : "?", renderer ? reinterpret_cast<const char*>(renderer) : "?");
}

OffscreenContext::~OffscreenContext() {
  if (impl_->display == EGL_NO_DISPLAY) return;
  eglMakeCurrent(impl_->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
  if (impl_->surface != EGL_NO_SURFACE) eglDestroySurface(impl_->display, impl_->surface);
  if (impl_->context != EGL_NO_CONTEXT) eglDestroyContext(impl_->display, impl_->context);
  eglTerminate(impl_->display);
}

}  // namespace charsim::viewer
