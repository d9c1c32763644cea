#pragma once
// OpenGL 4.5 core declarations only (no EGL): for the GL code that draws into whatever context
// is current (an EGL offscreen context or a window's). GL functions come straight from
// libOpenGL (glvnd exports the whole core API and dispatches to the current context's vendor).
#ifndef GL_GLEXT_PROTOTYPES
#define GL_GLEXT_PROTOTYPES 1
#endif
#include <GL/glcorearb.h>
