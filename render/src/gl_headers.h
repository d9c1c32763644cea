#pragma once
// EGL and OpenGL 4.5 core declarations (private to the GL sources). GL functions come straight
// from libOpenGL (glvnd exports the whole core API), so no loader is needed.
#include <EGL/egl.h>
#include <EGL/eglext.h>
#ifndef GL_GLEXT_PROTOTYPES
#define GL_GLEXT_PROTOTYPES 1
#endif
#include <GL/glcorearb.h>
