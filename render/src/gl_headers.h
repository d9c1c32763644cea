#pragma once
// EGL and OpenGL 4.5 core declarations (private to the GL sources). GL functions come straight
// from libOpenGL (glvnd exports the whole core API), so no loader is needed.
#include <EGL/egl.h>
#include <EGL/eglext.h>
#include "gl_core.h"
