"""OpenGL plumbing shared by the renderer: contexts, shader programs and error checks.

Every pass uses OpenGL 3.3 core through moderngl. A headless context comes from EGL (Mesa's
llvmpipe on a machine without a GPU, the driver's EGL on one with); a window supplies its own
context. Shader sources live in ``simulator/render/shaders/*.glsl``; a line
``#include "NAME.glsl"`` pastes another file from that folder, so constants and helpers shared by
several passes are written once.
"""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

import moderngl

SHADER_DIR = Path(__file__).with_name("shaders")
GLSL_VERSION = "#version 330 core\n"
_INCLUDE = re.compile(r'^\s*#include\s+"([\w.]+)"\s*$', re.MULTILINE)


class RenderError(RuntimeError):
    """The GL driver refused something (no context, a shader that does not compile, a GL error)."""


def headless_context() -> moderngl.Context:
    """A standalone OpenGL 3.3+ core context through EGL (no display needed)."""
    try:
        return moderngl.create_standalone_context(require=330, backend="egl")
    except Exception as error:  # moderngl raises plain Exception for a missing EGL/driver
        raise RenderError(
            f"no headless OpenGL 3.3 context through EGL ({error}); install Mesa's EGL "
            "(libegl1, libgl1-mesa-dri) or a GPU driver"
        ) from error


@cache
def shader_source(name: str) -> str:
    """The text of ``shaders/NAME`` with its ``#include`` lines expanded (one level deep each)."""
    path = SHADER_DIR / name
    if not path.is_file():
        raise RenderError(f"missing shader file {path}")
    text = path.read_text(encoding="utf-8")
    return _INCLUDE.sub(lambda match: shader_source(match.group(1)), text)


def program(ctx: moderngl.Context, vertex: str, fragment: str, defines: dict[str, int] | None = None
            ) -> moderngl.Program:
    """Compile and link a program from two shader files; ``defines`` become ``#define`` lines."""
    header = GLSL_VERSION + "".join(f"#define {key} {value}\n" for key, value in (defines or {}).items())
    try:
        return ctx.program(
            vertex_shader=header + shader_source(vertex),
            fragment_shader=header + shader_source(fragment),
        )
    except moderngl.Error as error:
        raise RenderError(f"shader {vertex} + {fragment} failed to build:\n{error}") from error


def check_errors(ctx: moderngl.Context, where: str) -> None:
    """Raise :class:`RenderError` if the GL error flag is set (``where`` names the pass)."""
    error = ctx.error
    if error != "GL_NO_ERROR":
        raise RenderError(f"OpenGL error {error} after {where}")
