"""The front camera: moderngl on a headless EGL context (Mesa llvmpipe on a CPU).

:class:`Renderer` owns one OpenGL context and its render targets at one image size. Each
:meth:`Renderer.render` builds the frame's geometry (:mod:`.scene`), draws the scene pass
into a float target (radiance + distance) and the post pass (sky, fog, rain, exposure) into
an 8-bit target, and reads it back as an (H, W, 3) ``uint8`` array, top row first.

Shader programs are compiled per combination of the condition's features (wet, snow,
headlights, streetlights; fog, rain) on first use and kept. Mesa's ``LP_NUM_THREADS`` is 1
unless set: one rasteriser thread per renderer, so parallel dataset workers do not
oversubscribe the cores.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vlm_case.sim.camera import shaders
from vlm_case.sim.camera.appearance import Appearance
from vlm_case.sim.camera.mount import CameraMount, CameraPose, camera_pose
from vlm_case.sim.camera.scene import SceneGeometry, SceneLayout, build_scene
from vlm_case.sim.camera.uniforms import post_defines, post_uniforms, scene_defines, scene_uniforms
from vlm_case.sim.route import Route
from vlm_case.validation import InvalidInputError, UnavailableError

MAX_SIZE_PX = 4096


class RendererUnavailableError(UnavailableError):
    """No OpenGL context could be made (moderngl missing, or no EGL driver)."""


def _cube() -> NDArray[np.float32]:
    """36 vertices of a unit cube centred at the origin: corner (3), face normal (3)."""
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            normal = np.zeros(3)
            normal[axis] = sign
            u, v = [i for i in range(3) if i != axis]
            corners = []
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, -1), (1, 1), (-1, 1)):
                corner = np.zeros(3)
                corner[axis] = 0.5 * sign
                corner[u], corner[v] = 0.5 * a, 0.5 * b
                corners.append(np.r_[corner, normal])
            faces.extend(corners)
    return np.asarray(faces, dtype=np.float32)


@dataclass(frozen=True, slots=True)
class Frame:
    """One rendered image and where it was taken from."""

    image: NDArray[np.uint8]
    pose: CameraPose
    mount: CameraMount


class Renderer:
    """A headless camera at one image size (see module docstring).

    Args:
        width_px, height_px: image size.
        mount: the camera's mount on the ego.
    """

    def __init__(
        self, width_px: int = 1280, height_px: int = 720, mount: CameraMount | None = None
    ):
        for name, value in (("width_px", width_px), ("height_px", height_px)):
            if not isinstance(value, int) or not 16 <= value <= MAX_SIZE_PX:
                raise InvalidInputError(
                    f"{name}: {value!r} is not an integer in [16, {MAX_SIZE_PX}]"
                )
        self.width_px, self.height_px = width_px, height_px
        self.mount = mount if mount is not None else CameraMount()
        os.environ.setdefault("LP_NUM_THREADS", "1")
        try:
            import moderngl
        except ImportError as error:
            raise RendererUnavailableError(
                "the camera needs moderngl: pip install 'vlm-case[render]'"
            ) from error
        try:
            options: Any = {"backend": "egl"}  # moderngl's stub types the keywords as a dict
            self._ctx = moderngl.create_standalone_context(require=330, **options)
        except Exception as error:  # moderngl raises bare Exceptions for driver failures
            raise RendererUnavailableError(
                "no headless OpenGL 3.3 context could be made through EGL "
                "(on Debian/Ubuntu: apt install libegl1 libgl1 libegl-mesa0 libgl1-mesa-dri): "
                f"{error}"
            ) from error
        self._moderngl = moderngl
        ctx = self._ctx
        size = (width_px, height_px)
        self._scene_texture = ctx.texture(size, 4, dtype="f2")
        # Nearest: a blend of a sky texel (distance 0) and a solid one is neither.
        self._scene_texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self._scene_target = ctx.framebuffer([self._scene_texture], ctx.depth_renderbuffer(size))
        self._output_target = ctx.framebuffer([ctx.renderbuffer(size, 3)])
        self._cube = ctx.buffer(_cube().tobytes())
        self._corners = ctx.buffer(np.array([-1, -1, 3, -1, -1, 3], dtype=np.float32).tobytes())
        self._programs: dict[tuple[str, tuple[str, ...]], Any] = {}
        # Per-frame data goes into buffers kept between frames (grown when needed), and each
        # program's vertex arrays over them are made once.
        self._buffers: dict[str, Any] = {}
        self._arrays: dict[tuple[str, tuple[str, ...]], Any] = {}

    def close(self) -> None:
        """Release the OpenGL context."""
        self._ctx.release()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def _program(self, kind: str, defines: tuple[str, ...]) -> Any:
        key = (kind, defines)
        if key not in self._programs:
            header = "#version 330\n" + "".join(f"#define {name}\n" for name in defines)
            if kind == "post":
                vertex, fragment = shaders.POST_VERTEX, shaders.POST_FRAGMENT
            else:
                vertex = shaders.RIBBON_VERTEX if kind == "ribbon" else shaders.BOX_VERTEX
                fragment = shaders.SCENE_FRAGMENT
            self._programs[key] = self._ctx.program(
                vertex_shader=vertex, fragment_shader=header + fragment
            )
        return self._programs[key]

    def _upload(self, name: str, data: bytes) -> Any:
        """Write ``data`` into the named buffer, growing it if it is too small."""
        buffer = self._buffers.get(name)
        size = max(len(data), 16)
        if buffer is None:
            buffer = self._ctx.buffer(reserve=max(size, 1 << 16), dynamic=True)
            self._buffers[name] = buffer
        elif buffer.size < size:
            buffer.orphan(2 * size)  # same buffer object: the vertex arrays stay valid
        if data:
            buffer.write(data)
        return buffer

    def _vertex_array(self, key: tuple[str, tuple[str, ...]], make: Any) -> Any:
        if key not in self._arrays:
            self._arrays[key] = make()
        return self._arrays[key]

    def render(
        self,
        route: Route,
        s_m: float,
        appearance: Appearance,
        *,
        lateral_offset_m: float = 0.0,
        heading_error_rad: float = 0.0,
        lead_s_m: float | None = None,
        layout: SceneLayout | None = None,
        seed: int = 0,
    ) -> Frame:
        """The camera image of the ego at lane pose (s, e_y, e_psi) on ``route``.

        Args:
            route: the road.
            s_m: the ego's arc length (its reference point).
            appearance: the condition's look (:func:`~.appearance.appearance_for`).
            lateral_offset_m, heading_error_rad: the ego's lane-frame pose.
            lead_s_m: arc length of the lead vehicle's centre, if there is one.
            layout: lanes and roadside (default: one lane either side, no guard rails).
            seed: places the roadside objects.
        """
        # 1. The ego's pose on the route, checked; the camera's pose from it.
        _check_pose(route, s_m, lateral_offset_m, heading_error_rad)
        layout = layout if layout is not None else SceneLayout()
        pose = camera_pose(
            route, s_m, lateral_offset_m, heading_error_rad, self.mount, appearance.jitter_rad
        )
        # 2. The geometry around it, and the shaders' inputs.
        geometry = build_scene(
            route,
            s_m,
            layout,
            seed,
            appearance.roadside_density,
            appearance.streetlight_spacing_m,
            lead_s_m=lead_s_m,
            lead_rgb=appearance.lead_rgb,
        )
        uniforms = scene_uniforms(
            route, s_m, lateral_offset_m, pose, layout, appearance, self.mount, self.aspect
        )
        # 3. Both passes, with the context current (several renderers may live in one process).
        with self._ctx:
            image = self._draw(geometry, scene_defines(appearance), uniforms, appearance, pose)
        return Frame(image=image, pose=pose, mount=self.mount)

    @property
    def aspect(self) -> float:
        """Width over height of the images."""
        return self.width_px / self.height_px

    def _draw(
        self,
        geometry: SceneGeometry,
        defines: tuple[str, ...],
        uniforms: dict[str, Any],
        a: Appearance,
        pose: CameraPose,
    ) -> NDArray[np.uint8]:
        """Both passes and the read-back (the context must be current)."""
        ctx, mgl = self._ctx, self._moderngl
        self._scene_target.use()
        ctx.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        ctx.enable(mgl.DEPTH_TEST)
        # Near occluders first, terrain last: the depth test then rejects hidden fragments early.
        self._draw_boxes(geometry, defines, uniforms)
        self._draw_ribbons(geometry, defines, uniforms)
        ctx.disable(mgl.DEPTH_TEST)
        self._post_pass(a, pose)
        data = self._output_target.read(components=3, alignment=1)
        image = np.frombuffer(data, dtype=np.uint8).reshape(self.height_px, self.width_px, 3)
        return np.ascontiguousarray(image[::-1])

    def _draw_boxes(
        self, geometry: SceneGeometry, defines: tuple[str, ...], uniforms: dict[str, Any]
    ) -> None:
        """The scene pass's instanced boxes (trees, poles, lamps, rails, the lead)."""
        ctx, mgl = self._ctx, self._moderngl
        boxes = self._upload("boxes", geometry.boxes.tobytes())
        if not len(geometry.boxes):
            return
        box_program = self._program("box", defines)
        _set_uniforms(box_program, uniforms)
        attributes = (
            ("in_centre", 3),
            ("in_size", 3),
            ("in_yaw", 1),
            ("in_rgb", 3),
            ("in_glow", 1),
            ("in_base_route", 2),
        )
        box_array = self._vertex_array(
            ("box", defines),
            lambda: ctx.vertex_array(
                box_program,
                [
                    (self._cube, "3f 3f", "in_corner", "in_face_normal"),
                    _layout(box_program, boxes, attributes),
                ],
            ),
        )
        box_array.render(mgl.TRIANGLES, instances=len(geometry.boxes))

    def _draw_ribbons(
        self, geometry: SceneGeometry, defines: tuple[str, ...], uniforms: dict[str, Any]
    ) -> None:
        """The scene pass's ribbons along the route (road, lanes, verges) and the terrain."""
        ctx, mgl = self._ctx, self._moderngl
        ribbon_program = self._program("ribbon", defines)
        _set_uniforms(ribbon_program, uniforms)
        vertices = self._upload("ribbon", geometry.ribbon_vertices.tobytes())
        indices = self._upload("indices", geometry.ribbon_indices.tobytes())
        ribbon = self._vertex_array(
            ("ribbon", defines),
            lambda: ctx.vertex_array(
                ribbon_program,
                [(vertices, "3f 2f 1f", "in_position", "in_route", "in_kind")],
                index_buffer=indices,
                index_element_size=4,
            ),
        )
        ribbon.render(mgl.TRIANGLES, vertices=len(geometry.ribbon_indices))

    def _post_pass(self, a: Appearance, pose: CameraPose) -> None:
        """Sky, fog, rain, exposure and tone from the scene pass into the 8-bit target."""
        ctx, mgl = self._ctx, self._moderngl
        defines = post_defines(a)
        post = self._program("post", defines)
        _set_uniforms(post, post_uniforms(a, pose, self.mount, (self.width_px, self.height_px)))
        self._output_target.use()
        self._scene_texture.use(0)
        quad = self._vertex_array(
            ("post", defines),
            lambda: ctx.vertex_array(post, [(self._corners, "2f", "in_corner")]),
        )
        quad.render(mgl.TRIANGLES)


def _check_pose(
    route: Route, s_m: float, lateral_offset_m: float, heading_error_rad: float
) -> None:
    """Refuse a pose that is not finite or not on the route."""
    for name, value in (
        ("s_m", s_m),
        ("lateral_offset_m", lateral_offset_m),
        ("heading_error_rad", heading_error_rad),
    ):
        if not math.isfinite(value):
            raise InvalidInputError(f"{name}: must be finite, got {value}")
    if not float(route.s_m[0]) <= s_m <= route.end_s_m:
        raise InvalidInputError(
            f"s_m: {s_m} is outside the route [{route.s_m[0]:.1f}, {route.end_s_m:.1f}] m"
        )


def _layout(program: Any, buffer: Any, attributes: tuple[tuple[str, int], ...]) -> tuple[Any, ...]:
    """A per-instance buffer layout that skips the attributes the compiler dropped."""
    formats, names = [], []
    for name, floats in attributes:
        if name in program:
            formats.append(f"{floats}f")
            names.append(name)
        else:
            formats.append(f"{4 * floats}x")
    return (buffer, " ".join(formats) + "/i", *names)


def _set_uniforms(program: Any, values: dict[str, Any]) -> None:
    """Set the uniforms a program uses (the compiler drops the others)."""
    for name, value in values.items():
        uniform = program.get(name, None)
        if uniform is not None:
            uniform.value = value
