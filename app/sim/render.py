"""Cheap geometry for camera renders: tiled boxes and simplified robot meshes (TinyRenderer's cost model).

TinyRenderer (pybullet's software rasteriser) loops over every pixel of a triangle's screen bounding
box and shades each fragment that passes the depth test. Two triangles spanning a 5 m floor therefore
cost a full-image pass each, and the ~30k triangles of the two iiwa arms cost their vertex work even
where they cover a few hundred pixels. :func:`tiled_box_mesh` keeps a box's surfaces but splits them
into small triangles; :func:`cluster_mesh` and :func:`render_urdf` give the robot visual meshes with
a fraction of the triangles (collision geometry untouched: physics is unchanged).

:func:`load_renderer` picks the rasteriser of a client: pybullet's ``eglRenderer`` plugin (OpenGL
through EGL; Mesa's llvmpipe on a machine without a GPU) where it works, TinyRenderer otherwise.

Three behaviours of the plugin (pybullet 3.2.7) are worked around here, through the EGL and OpenGL
libraries the plugin itself draws with (:func:`prepare_egl_draw`, before every drawing):

- Its OpenGL context is made current once, when the plugin is loaded, and never again; unloading
  a client's plugin leaves no context current. A second EGL client in the same process therefore
  drew every other client's images with its own context (wrong or no geometry), and after it was
  closed the others drew garbage. Each client's display, surface and context are kept at load time
  and made current before each of its drawings.
- Each drawing clears the plugin's whole 2560 x 2048 off-screen buffer (colour, depth, stencil),
  whatever the requested image size: ~17 ms of CPU on llvmpipe, more than drawing a 640 x 480 scene.
  A scissor box of the requested size limits the clear (and the drawing, which the viewport already
  limits) to the pixels read back: the same images.
- Its OpenGL renderer draws a shadow-map pass before every image although ``getCameraImage`` asks
  for no shadow (``shadow=0``, which TinyRenderer obeys): ~7 ms of CPU a 640 x 480 image, and a
  stray shadow across the table. The switch is a file-level flag of the plugin's library
  (``useShadowMap``, true); :func:`plugin_shadow_flag` finds it through the library's symbol table.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import os
import re
import shutil
import struct
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from app.egl_probe import egl_available, egl_plugin_path  # noqa: F401 (egl_available re-exported)

#: pybullet's renderer ids by the names ``robot.stereo.render.renderer`` resolves to.
RENDERERS = {"egl": pb.ER_BULLET_HARDWARE_OPENGL, "tiny": pb.ER_TINY_RENDERER}


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Silence file descriptors 1 and 2 for the block: the EGL plugin prints its device list and its
    greetings from C (loading, first drawing, unloading), which would litter the command line's output."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    libc.fflush(None)
    saved = [os.dup(fd) for fd in (1, 2)]
    try:
        with open(os.devnull, "wb") as null:
            for fd in (1, 2):
                os.dup2(null.fileno(), fd)
        yield
    finally:
        libc.fflush(None)
        for fd, copy in zip((1, 2), saved):
            os.dup2(copy, fd)
            os.close(copy)


#: OpenGL's names of the texture filter and wrap parameters and of their values used here.
_GL_TEXTURE_MAG_FILTER, _GL_TEXTURE_MIN_FILTER, _GL_TEXTURE_WRAP_S, _GL_TEXTURE_WRAP_T = 0x2800, 0x2801, 0x2802, 0x2803
_GL_NEAREST, _GL_REPEAT = 0x2600, 0x2901
#: The texture unit the plugin binds an object's texture to before drawing it (a sampler bound there changes the images).
_TEXTURE_UNIT_DIFFUSE = 0
#: Each client's nearest-texel sampler object (:func:`_nearest_sampler`; entries go with :func:`forget_renderer`).
_NEAREST_SAMPLERS: dict[int, int] = {}
#: TinyRenderer's colour where no body is drawn (RGB, 0-1): white.
TINY_BACKGROUND_RGB = (1.0, 1.0, 1.0)
#: EGL's name of the draw surface in ``eglGetCurrentSurface``.
_EGL_DRAW = 0x3059
#: OpenGL's capability number of the scissor test.
_GL_SCISSOR_TEST = 0x0C11


@dataclass(frozen=True)
class EglContext:
    """The EGL display, surface and context the plugin of one pybullet client draws with (opaque handles)."""

    display: int
    surface: int
    context: int


#: The plugin's context of each pybullet client that loaded it (entries go with :func:`forget_renderer`).
_EGL_CONTEXTS: dict[int, EglContext] = {}


@functools.cache
def _gl_libraries() -> tuple[ctypes.CDLL, ctypes.CDLL]:
    """(libEGL, libOpenGL) through which the plugin draws (GLVND dispatches both to the current context)."""
    egl = ctypes.CDLL(ctypes.util.find_library("EGL") or "libEGL.so.1")
    gl = ctypes.CDLL(ctypes.util.find_library("OpenGL") or "libOpenGL.so.0")
    for name in ("eglGetCurrentDisplay", "eglGetCurrentContext", "eglGetCurrentSurface"):
        getattr(egl, name).restype = ctypes.c_void_p
    egl.eglGetCurrentSurface.argtypes = [ctypes.c_int]
    egl.eglMakeCurrent.argtypes = [ctypes.c_void_p] * 4
    egl.eglMakeCurrent.restype = ctypes.c_uint
    gl.glScissor.argtypes = [ctypes.c_int] * 4
    gl.glEnable.argtypes = [ctypes.c_uint]
    gl.glDisable.argtypes = [ctypes.c_uint]
    gl.glClearColor.argtypes = [ctypes.c_float] * 4
    gl.glGenSamplers.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_uint)]
    gl.glSamplerParameteri.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.c_int]
    gl.glBindSampler.argtypes = [ctypes.c_uint, ctypes.c_uint]
    gl.glIsProgram.argtypes = [ctypes.c_uint]
    gl.glIsProgram.restype = ctypes.c_ubyte
    gl.glGetAttachedShaders.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_uint)]
    gl.glGetShaderiv.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_int)]
    gl.glGetShaderSource.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_int), ctypes.c_char_p]
    gl.glShaderSource.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_char_p), ctypes.POINTER(ctypes.c_int)]
    gl.glCompileShader.argtypes = [ctypes.c_uint]
    gl.glLinkProgram.argtypes = [ctypes.c_uint]
    gl.glGetProgramiv.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_int)]
    gl.glGetActiveUniform.argtypes = [ctypes.c_uint, ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_int),
                                      ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_uint), ctypes.c_char_p]
    gl.glGetUniformLocation.argtypes = [ctypes.c_uint, ctypes.c_char_p]
    gl.glGetUniformLocation.restype = ctypes.c_int
    return egl, gl


def _current_egl_context() -> EglContext | None:
    egl, _ = _gl_libraries()
    handles = egl.eglGetCurrentDisplay(), egl.eglGetCurrentSurface(_EGL_DRAW), egl.eglGetCurrentContext()
    return None if not all(handles) else EglContext(*handles)


#: Name of the plugin library's shadow-map switch (a C++ file-level ``bool``, initialised true).
_SHADOW_FLAG_SYMBOL = b"useShadowMap"


def _elf_symbol_offset(path: str, name: bytes) -> int | None:
    """Value (offset from the load address) of the symbol ``name`` in the ELF64 shared library ``path``'s symbol
    table, None where the file is no little-endian ELF64 or has no such symbol (stripped)."""
    data = Path(path).read_bytes()
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        return None
    section_offset, = struct.unpack_from("<Q", data, 0x28)
    entry_size, count = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, section_offset + k * entry_size) for k in range(count)]
    for kind, link, offset, size, item in ((s[1], s[6], s[4], s[5], s[9]) for s in sections):
        if kind != 2 or item == 0:  # SHT_SYMTAB
            continue
        strings = sections[link][4]
        for at in range(offset, offset + size, item):
            name_at, _, _, _, value, _ = struct.unpack_from("<IBBHQQ", data, at)
            end = data.index(b"\0", strings + name_at)
            if data[strings + name_at:end] == name:
                return value
    return None


@functools.cache
def plugin_shadow_flag() -> ctypes.c_ubyte | None:
    """The loaded plugin library's shadow-map switch (1: a shadow pass before every image), None where it cannot be
    found (not loaded in this process, stripped library, no ``/proc``): then the plugin keeps drawing its pass."""
    path = egl_plugin_path()
    offset = None if path is None else _elf_symbol_offset(path, _SHADOW_FLAG_SYMBOL)
    if offset is None:
        return None
    real = os.path.realpath(path)
    try:
        # Pinned for the process: pybullet closes the library when its last client disconnects, and the loader may then
        # unmap it and put another library where it was (seen: matplotlib's), leaving this cached address to corrupt
        # that library or crash the process at the next drawing.
        ctypes.CDLL(real, mode=os.RTLD_NOLOAD | os.RTLD_NODELETE | os.RTLD_LAZY)
    except OSError:
        return None  # not loaded in this process: no switch to set
    try:
        with open("/proc/self/maps", encoding="utf-8") as maps:
            starts = [int(line.split("-", 1)[0], 16) for line in maps
                      if line.rstrip().endswith(real) and int(line.split()[2], 16) == 0]
    except OSError:
        return None
    if not starts:
        return None
    flag = ctypes.c_ubyte.from_address(min(starts) + offset)
    return flag if flag.value in (0, 1) else None  # a bool: anything else means the symbol was misread


def _nearest_sampler(client: int) -> int:
    """``client``'s OpenGL sampler object that samples the nearest texel without mipmaps (made once, in its context)."""
    if client not in _NEAREST_SAMPLERS:
        _, gl = _gl_libraries()
        name = ctypes.c_uint(0)
        gl.glGenSamplers(1, ctypes.byref(name))
        for parameter in (_GL_TEXTURE_MIN_FILTER, _GL_TEXTURE_MAG_FILTER):
            gl.glSamplerParameteri(name.value, parameter, _GL_NEAREST)
        for parameter in (_GL_TEXTURE_WRAP_S, _GL_TEXTURE_WRAP_T):
            gl.glSamplerParameteri(name.value, parameter, _GL_REPEAT)
        _NEAREST_SAMPLERS[client] = name.value
    return _NEAREST_SAMPLERS[client]


#: TinyRenderer's light coefficients (pybullet's defaults for ``getCameraImage``): a fragment's colour is its texel times
#: ambient + diffuse * max(0, n.l) + specular * s, with s at most 1 (its specular exponent makes s ~1 where n.l > 0).
TINY_AMBIENT, TINY_DIFFUSE, TINY_SPECULAR = 0.6, 0.35, 0.05
#: The line of the plugin's fragment shader that shades a camera image's fragments (its instancing shader; the two
#: shadow-map shaders are not used for ``getCameraImage`` here): half-Lambert ``0.5 + 0.5 n.l`` over an ambient 0.5.
_EGL_SHADING = b"cf = intensity*(vec3(1.0,1.0,1.0)-ambient)+ambient;"
# TinyRenderer's law instead. The min(., 0) terms add nothing (ambient and intensity are never negative) but keep every
# input of the old line in use, so the relinked program has the same active uniforms at the same locations.
_TINY_SHADING = (f"cf = vec3({TINY_AMBIENT} + {TINY_DIFFUSE} * max(dot(normalize(normal), lightDir), 0.0)"
                 f" + {TINY_SPECULAR} * step(0.0, dot(normalize(normal), lightDir)))"
                 " + min(ambient, vec3(0.0)) + min(vec3(intensity), vec3(0.0));").encode()
#: OpenGL enums of the shader queries used here.
_GL_FRAGMENT_SHADER, _GL_SHADER_TYPE, _GL_COMPILE_STATUS, _GL_LINK_STATUS = 0x8B30, 0x8B4F, 0x8B81, 0x8B82
_GL_SHADER_SOURCE_LENGTH, _GL_ACTIVE_UNIFORMS = 0x8B88, 0x8B86
#: Highest OpenGL object name searched for the plugin's programs (it makes about 30 objects when it loads).
_MAX_GL_NAME = 256
#: Per client: the plugin's camera-image fragment shader (program, shader, original source) and whether they shade as
#: TinyRenderer now (:func:`_set_tiny_shading`; entries go with :func:`forget_renderer`).
_SHADERS: dict[int, tuple[list[tuple[int, int, bytes]], bool]] = {}


def _shader_source(shader: int) -> bytes:
    _, gl = _gl_libraries()
    length = ctypes.c_int(0)
    gl.glGetShaderiv(shader, _GL_SHADER_SOURCE_LENGTH, ctypes.byref(length))
    buffer = ctypes.create_string_buffer(length.value + 1)
    gl.glGetShaderSource(shader, length.value + 1, None, buffer)
    return buffer.value


def _uniform_locations(program: int) -> dict[bytes, int]:
    _, gl = _gl_libraries()
    count = ctypes.c_int(0)
    gl.glGetProgramiv(program, _GL_ACTIVE_UNIFORMS, ctypes.byref(count))
    locations = {}
    for index in range(count.value):
        name, length, size, kind = ctypes.create_string_buffer(256), ctypes.c_int(), ctypes.c_int(), ctypes.c_uint()
        gl.glGetActiveUniform(program, index, 256, ctypes.byref(length), ctypes.byref(size), ctypes.byref(kind), name)
        locations[name.value] = gl.glGetUniformLocation(program, name.value)
    return locations


def _relink(program: int, shader: int, source: bytes) -> bool:
    """Recompile ``shader`` from ``source`` and relink ``program``; whether both succeeded with the same uniforms."""
    _, gl = _gl_libraries()
    before = _uniform_locations(program)
    text = ctypes.c_char_p(source)
    gl.glShaderSource(shader, 1, ctypes.byref(text), None)
    gl.glCompileShader(shader)
    compiled, linked = ctypes.c_int(0), ctypes.c_int(0)
    gl.glGetShaderiv(shader, _GL_COMPILE_STATUS, ctypes.byref(compiled))
    if compiled.value:
        gl.glLinkProgram(program)
        gl.glGetProgramiv(program, _GL_LINK_STATUS, ctypes.byref(linked))
    return bool(compiled.value and linked.value) and _uniform_locations(program) == before


def _set_tiny_shading(client: int, on: bool) -> None:
    """Make the plugin's camera-image fragment shader of ``client`` (its context current) shade as TinyRenderer (``on``)
    or as the plugin does. The plugin caches its uniforms' locations when it loads, so a rewrite that would move one (or fail
    to compile) is undone at once: RuntimeError then, the plugin's own shading kept."""
    if client not in _SHADERS:
        _, gl = _gl_libraries()
        found = []
        for program in range(1, _MAX_GL_NAME):
            if not gl.glIsProgram(program):
                continue
            count, shaders = ctypes.c_int(0), (ctypes.c_uint * 8)()
            gl.glGetAttachedShaders(program, 8, ctypes.byref(count), shaders)
            for shader in shaders[:count.value]:
                kind = ctypes.c_int(0)
                gl.glGetShaderiv(shader, _GL_SHADER_TYPE, ctypes.byref(kind))
                source = _shader_source(shader) if kind.value == _GL_FRAGMENT_SHADER else b""
                if _EGL_SHADING in source:
                    found.append((program, shader, source))
        _SHADERS[client] = (found, False)
    found, shaded = _SHADERS[client]
    if shaded == on:
        return
    for program, shader, source in found:
        if not _relink(program, shader, source.replace(_EGL_SHADING, _TINY_SHADING) if on else source):
            for back_program, back_shader, back_source in found:
                _relink(back_program, back_shader, back_source)
            _SHADERS[client] = (found, False)
            raise RuntimeError("the EGL plugin's shaders could not be given TinyRenderer's shading here: set "
                               "robot.stereo.render.egl_tiny_shading = false")
    _SHADERS[client] = (found, on)


def prepare_egl_draw(client: int, width_px: int, height_px: int, scissor: bool, shadow_map: bool = True,
                     background_rgb: tuple[float, float, float] | None = None, nearest_textures: bool = False,
                     tiny_shading: bool = False) -> None:
    """Before a drawing of ``client`` through the plugin: make its context current; with ``scissor``, limit the
    plugin's buffer clear to the ``width_px`` x ``height_px`` image it reads back (else the whole buffer, the old
    path); ``shadow_map`` False skips the plugin's shadow-map pass (where :func:`plugin_shadow_flag` finds its switch;
    it holds for the whole process, so it is set before each drawing); ``background_rgb`` (0-1 each): the colour the
    plugin clears to, where no body is drawn (None keeps the plugin's, a pale lavender; it never sets one itself);
    ``nearest_textures``: textures are sampled at the nearest texel, as TinyRenderer does, through a sampler object bound
    to texture unit 0 (the plugin sets trilinear mipmapped filtering on each texture before each drawing, which blurred a
    512 px texture drawn on 20 px to a few smooth blobs; a bound sampler overrides a texture's own filter); False
    unbinds it (the plugin's filtering, the old path); ``tiny_shading``: fragments are shaded with TinyRenderer's law
    (:data:`TINY_AMBIENT` ...) instead of the plugin's half-Lambert law (:func:`_set_tiny_shading`; False restores the
    plugin's shader)."""
    context = _EGL_CONTEXTS.get(client)
    if context is None:
        return
    flag = plugin_shadow_flag()
    if flag is not None:
        flag.value = 1 if shadow_map else 0
    egl, gl = _gl_libraries()
    if not egl.eglMakeCurrent(context.display, context.surface, context.surface, context.context):
        raise RuntimeError(f"the EGL renderer's context of pybullet client {client} could not be made current")
    if background_rgb is not None:
        gl.glClearColor(*(float(c) for c in background_rgb), 1.0)
    gl.glBindSampler(_TEXTURE_UNIT_DIFFUSE, _nearest_sampler(client) if nearest_textures else 0)
    _set_tiny_shading(client, tiny_shading)
    if scissor:
        gl.glEnable(_GL_SCISSOR_TEST)
        gl.glScissor(0, 0, int(width_px), int(height_px))
    else:
        gl.glDisable(_GL_SCISSOR_TEST)


def forget_renderer(client: int) -> None:
    """Drop what :func:`load_renderer` kept of ``client`` (call when the client disconnects)."""
    _EGL_CONTEXTS.pop(client, None)
    _NEAREST_SAMPLERS.pop(client, None)
    _SHADERS.pop(client, None)


def load_renderer(client: int, choice: str) -> str:
    """Give ``client`` its rasteriser and name it ('egl' or 'tiny'), before any body is created.

    Parameters
    ----------
    client : int
        A pybullet client (never the default one: the plugin is loaded per client).
    choice : {'auto', 'egl', 'tiny'}
        'auto' loads the EGL plugin where :func:`egl_available`, else keeps TinyRenderer; 'egl'
        insists (RuntimeError where it is missing); 'tiny' keeps TinyRenderer.

    Notes
    -----
    The plugin draws only the visual shapes created after it is loaded, and once loaded it serves
    TinyRenderer's requests too: a client has one rasteriser for its lifetime.
    """
    if choice == "tiny":
        return "tiny"
    if not egl_available():
        if choice == "egl":
            raise RuntimeError("robot.stereo.render.renderer = 'egl', but pybullet's eglRenderer plugin does not work here "
                               "(no EGL/Mesa?): use 'auto' or 'tiny'")
        return "tiny"
    if not load_egl_plugin(client):
        if choice == "egl":
            raise RuntimeError("pybullet's eglRenderer plugin failed to load into this client")
        return "tiny"
    return "egl"


def load_egl_plugin(client: int) -> bool:
    """Load the EGL plugin into ``client`` without probing (:func:`load_renderer` probes first; a render worker whose
    parent's probe passed skips it: a probe costs a fresh interpreter); whether it loaded."""
    with quiet_stdout():
        plugin = pb.loadPlugin(egl_plugin_path(), "_eglRendererPlugin", physicsClientId=client)
    if plugin < 0:
        return False
    # The plugin made its new context current while loading: keep it, to make it current again before each drawing.
    context = _current_egl_context()
    if context is not None:
        _EGL_CONTEXTS[client] = context
    return True


def tiled_box_mesh(half_extents: NDArray[np.float64], tile_m: float) -> tuple[list[list[float]], list[int], list[list[float]]]:
    """The six faces of a box centred at the origin, each split into a grid of tiles of edge <= ``tile_m``.

    Parameters
    ----------
    half_extents : (3,) array
        Half sizes along x, y, z, m.
    tile_m : float
        Largest tile edge, m (> 0).

    Returns
    -------
    vertices : list of (3,) lists
        Corner positions, m.
    indices : list of int
        Three vertex indices per triangle, counter-clockwise seen from outside the box.
    normals : list of (3,) lists
        The outward face normal at each vertex (flat shading, as a primitive box).
    """
    half = np.asarray(half_extents, dtype=np.float64)
    vertices: list[list[float]] = []
    normals: list[list[float]] = []
    indices: list[int] = []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        nu, nv = (max(1, int(np.ceil(2.0 * half[a] / tile_m))) for a in (u, v))
        for sign in (-1.0, 1.0):
            normal = [0.0, 0.0, 0.0]
            normal[axis] = sign
            base = len(vertices)
            for i in range(nu + 1):
                for j in range(nv + 1):
                    p = [0.0, 0.0, 0.0]
                    p[axis] = sign * half[axis]
                    p[u] = -half[u] + 2.0 * half[u] * i / nu
                    p[v] = -half[v] + 2.0 * half[v] * j / nv
                    vertices.append(p)
                    normals.append(list(normal))
            # (u, v, axis) is right-handed for axis 0 and 2 and left-handed for 1: flip where the winding points inwards.
            flip = (sign > 0) != (axis != 1)
            for i in range(nu):
                for j in range(nv):
                    a = base + i * (nv + 1) + j
                    b = a + nv + 1
                    for tri in ((a, b, b + 1), (a, b + 1, a + 1)):
                        indices += [tri[0], tri[2], tri[1]] if flip else list(tri)
    return vertices, indices, normals


#: TinyRenderer's texture layout of a box (bullet3's ``cube_vertices_textured``, examples/OpenGLWindow/ShapeData.h):
#: per corner of each face, the corner's sign along x, y, z and its (u, v); each face shows its own quarter x quarter
#: of the image. The EGL plugin maps a ``GEOM_BOX`` through its convex-hull path instead (a projection centred on the
#: image, another part of it, turned), so the same box showed other texture on every face there.
TINY_BOX_LAYOUT = np.array([
    [-1, -1, 1, 0.75, 0.25], [1, -1, 1, 1.0, 0.25], [1, 1, 1, 1.0, 0.0], [-1, 1, 1, 0.75, 0.0],
    [-1, -1, -1, 0.5, 0.25], [1, -1, -1, 0.25, 0.25], [1, 1, -1, 0.25, 0.0], [-1, 1, -1, 0.5, 0.0],
    [-1, -1, -1, 0.5, 0.0], [-1, 1, -1, 0.75, 0.0], [-1, 1, 1, 0.75, 0.25], [-1, -1, 1, 0.5, 0.25],
    [1, -1, -1, 0.25, 0.5], [1, 1, -1, 0.25, 0.25], [1, 1, 1, 0.0, 0.25], [1, -1, 1, 0.0, 0.5],
    [-1, -1, -1, 0.25, 0.5], [-1, -1, 1, 0.25, 0.25], [1, -1, 1, 0.5, 0.25], [1, -1, -1, 0.5, 0.5],
    [-1, 1, -1, 0.0, 0.0], [-1, 1, 1, 0.0, 0.25], [1, 1, 1, 0.25, 0.25], [1, 1, -1, 0.25, 0.0],
])
#: Triangles of :data:`TINY_BOX_LAYOUT` (``cube_indices``), counter-clockwise from outside.
TINY_BOX_TRIANGLES = np.array([
    [0, 1, 2], [0, 2, 3], [6, 5, 4], [7, 6, 4], [10, 9, 8], [11, 10, 8],
    [12, 13, 14], [12, 14, 15], [18, 17, 16], [19, 18, 16], [20, 21, 22], [20, 22, 23],
])


def write_textured_box_obj(path: Path, half_extents: NDArray[np.float64]) -> Path:
    """Write a box centred at the origin as a Wavefront OBJ with TinyRenderer's texture layout (:data:`TINY_BOX_LAYOUT`).

    Loaded as a ``GEOM_MESH`` visual under the EGL plugin, a textured box shows the texels TinyRenderer shows on its
    ``GEOM_BOX`` (the plugin reads an OBJ's ``vt`` with TinyRenderer's convention: measured by
    tests/sim/test_render.py).

    Parameters
    ----------
    path : Path
        File to write.
    half_extents : (3,) array
        Half sizes along x, y, z, m.

    Returns
    -------
    Path
        ``path``.
    """
    corners = TINY_BOX_LAYOUT[:, :3] * np.asarray(half_extents, dtype=np.float64)
    # Flat shading: each face's four corners share the normal of the axis along which they all have one sign.
    normals = np.zeros((len(TINY_BOX_LAYOUT), 3))
    for face in range(0, len(TINY_BOX_LAYOUT), 4):
        signs = TINY_BOX_LAYOUT[face:face + 4, :3]
        axis = int(np.flatnonzero(np.all(signs == signs[0], axis=0))[0])
        normals[face:face + 4, axis] = signs[0, axis]
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in corners]
    lines += [f"vt {u:.9g} {v:.9g}" for u, v in TINY_BOX_LAYOUT[:, 3:]]
    lines += [f"vn {x:.9g} {y:.9g} {z:.9g}" for x, y, z in normals]
    lines += ["f " + " ".join(f"{k + 1}/{k + 1}/{k + 1}" for k in tri) for tri in TINY_BOX_TRIANGLES]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")
    return Path(path)


def read_obj(path: Path) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Vertices (n, 3) and triangles (m, 3) (0-based; polygons fanned) of a Wavefront OBJ file."""
    vertices, faces = [], []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        if line.startswith("v "):
            vertices.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("f "):
            corner = [int(token.split("/")[0]) for token in line.split()[1:]]
            faces += [[corner[0] - 1, corner[k] - 1, corner[k + 1] - 1] for k in range(1, len(corner) - 1)]
    return np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)


def cluster_mesh(vertices: NDArray[np.float64], faces: NDArray[np.int64], cell_m: float) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Simplify a triangle mesh by vertex clustering: one vertex (the mean) per occupied grid cell.

    Triangles whose corners fall into fewer than three distinct cells vanish, as do duplicates. The
    result deviates from the surface by at most about one cell diagonal.

    Parameters
    ----------
    vertices : (n, 3) array
        Vertex positions, m.
    faces : (m, 3) int array
        Triangles (vertex indices, counter-clockwise from outside).
    cell_m : float
        Grid cell edge, m (> 0).

    Returns
    -------
    vertices : (k, 3) array
    faces : (l, 3) int array
        The simplified mesh, same orientation.
    """
    cells = np.floor(vertices / cell_m).astype(np.int64)
    _, cluster, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.reshape(-1)
    merged = np.zeros((len(counts), 3))
    np.add.at(merged, cluster, vertices)
    merged /= counts[:, None]
    tri = cluster[faces]
    keep = (tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])
    tri = tri[keep]
    # Drop duplicate triangles (same corners in any rotation), keeping the first's orientation.
    rolled = tri[np.arange(len(tri))[:, None], (np.argmin(tri, axis=1)[:, None] + np.arange(3)) % 3]
    _, first = np.unique(rolled, axis=0, return_index=True)
    tri = tri[np.sort(first)]
    used, remap = np.unique(tri, return_inverse=True)
    return merged[used], remap.reshape(tri.shape)


def vertex_normals(vertices: NDArray[np.float64], faces: NDArray[np.int64]) -> NDArray[np.float64]:
    """Area-weighted unit normals (n, 3) at the vertices of a triangle mesh."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    face_normals = np.cross(b - a, c - a)
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_normals)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0, length, 1.0)


def write_obj(path: Path, vertices: NDArray[np.float64], faces: NDArray[np.int64], mtllib: str | None = None) -> None:
    """Write a triangle mesh with per-vertex normals as a Wavefront OBJ (optionally naming a material library)."""
    normals = vertex_normals(vertices, faces)
    lines = [f"mtllib {mtllib}", "usemtl None"] if mtllib else []
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in normals]
    lines += [f"f {a + 1}//{a + 1} {b + 1}//{b + 1} {c + 1}//{c + 1}" for a, b, c in faces]
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


#: A mesh reference inside one <visual> or <collision> element (the lazy match never leaves its element).
_MESH = re.compile(r'(<(visual|collision)>(?:(?!</\2>).)*?<mesh filename=")([^"]+)(")', re.S)


def render_urdf(urdf_path: Path, out_dir: Path, cell_m: float) -> Path:
    """A copy of ``urdf_path`` in ``out_dir`` whose visual meshes are simplified with :func:`cluster_mesh`.

    Collision meshes are referenced by absolute path, unchanged, so the loaded body's physics is the
    original's; only what a camera draws changes. Material libraries are copied beside the simplified
    meshes so the links keep their colours.
    """
    urdf_path = Path(urdf_path).resolve()
    out_dir = Path(out_dir)
    done: dict[Path, Path] = {}

    def swap(match: re.Match[str]) -> str:
        source = (urdf_path.parent / match.group(3)).resolve()
        if match.group(2) == "collision" or source.suffix.lower() != ".obj":
            return f"{match.group(1)}{source}{match.group(4)}"
        if source not in done:
            vertices, faces = read_obj(source)
            simple_v, simple_f = cluster_mesh(vertices, faces, cell_m)
            mtl = source.with_suffix(".mtl")
            mtllib = None
            if mtl.exists():
                shutil.copyfile(mtl, out_dir / mtl.name)
                mtllib = mtl.name
            target = out_dir / f"{source.stem}_render.obj"
            write_obj(target, simple_v, simple_f, mtllib)
            done[source] = target
        return f"{match.group(1)}{done[source]}{match.group(4)}"

    target = out_dir / urdf_path.name
    target.write_text(_MESH.sub(swap, urdf_path.read_text(encoding="utf-8")), encoding="utf-8")
    return target
