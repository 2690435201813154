"""The meshcat scene of a run: options, frames, geometry, camera, and the HTML export."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError, PdpsoError, ShapeError, UnknownNameError, URDFError
from pdpso.files import atomic_write
from pdpso.model.arm import Arm
from pdpso.sim.result import SimResult
from pdpso.viz.meshes import MeshFile, mesh_file
from pdpso.viz.page import _RecordingWindow

try:
    import meshcat
    import meshcat.geometry as mg
    import umsgpack
    from pinocchio.visualize import MeshcatVisualizer
except ImportError as e:  # pragma: no cover - meshcat is a dependency; this names the fix
    raise PdpsoError(f"pdpso.viz needs meshcat: run `pip install meshcat` ({e})") from e


Array = np.ndarray

#: Camera presets: direction from the centre of the motion towards the camera (world frame).
CAMERAS: dict[str, tuple[float, float, float]] = {
    "front": (0.0, -1.0, 0.0),
    "back": (0.0, 1.0, 0.0),
    "right": (1.0, 0.0, 0.0),
    "left": (-1.0, 0.0, 0.0),
    "top": (0.0, -0.3, 1.0),
    "iso": (1.0, -1.0, 0.7),
}
GEOMETRIES = ("visual", "collision")
ROOT = "pdpso"  # every pdpso object lives below /meshcat/pdpso
ACTUAL_COLOR = 0x1F77B4  # actual tool path
DESIRED_COLOR = 0x2CA02C  # desired tool path; the ghost has the same hue
GHOST_RGBA = (0.17, 0.63, 0.17, 0.35)
#: what the view can show, as a fraction of the radius of the scene the camera frames (0.5 %:
#: about 1.5 pixels of an 800 × 600 view): the actual tool path is drawn only where it is
#: farther than this from the desired one, and a link of the ghost only while it is this far
#: from the arm's (else the two coincide and their surfaces z-fight)
VISUAL_TOLERANCE = 0.005
_BACKGROUND = ([0.97, 0.97, 0.98], [0.78, 0.8, 0.84])  # top, bottom
_FOV = 75.0  # meshcat's default camera: vertical field of view [deg]
_MAX_TRACE_POINTS = 2000
_MESH_SUFFIXES = (".dae", ".stl", ".obj")


# ---------------------------------------------------------------------------------- options
@dataclass(frozen=True)
class _Options:
    """Scene options shared by :func:`export_html` and :func:`show` (documented there)."""

    item: int = 0
    fps: float = 30.0
    decimate: int | None = None
    camera: str | Sequence[float] = "auto"
    ghost: bool = True
    traces: bool = True
    geometry: str = "visual"
    ghost_geometry: str = "auto"
    at: float | None = None
    loop: bool = True
    progress: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.item, bool) or not isinstance(self.item, int | np.integer):
            raise ConfigError("item", "a batch item index (int)", self.item)
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ConfigError("fps", "a finite frame rate > 0 [1/s]", self.fps)
        if self.decimate is not None and not (
            isinstance(self.decimate, int | np.integer) and self.decimate >= 1
        ):
            raise ConfigError("decimate", "None or an integer >= 1", self.decimate)
        if self.geometry not in GEOMETRIES:
            raise UnknownNameError("geometry kind", self.geometry, list(GEOMETRIES))
        if self.ghost_geometry not in ("auto", *GEOMETRIES):
            raise UnknownNameError("ghost geometry", self.ghost_geometry, ["auto", *GEOMETRIES])
        if isinstance(self.camera, str):
            if self.camera not in ("auto", *CAMERAS):
                raise UnknownNameError("camera preset", self.camera, ["auto", *CAMERAS])
        else:
            d = np.asarray(self.camera, dtype=float)
            if d.shape != (3,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
                raise ShapeError("camera", "a preset name or a non-zero direction (3,)", d.shape)
        if self.at is not None and not np.isfinite(self.at):
            raise ConfigError("at", "None or a finite time [s]", self.at)


#: the scene options: the keyword-only parameters of :func:`export_html`, which :func:`show`
#: and :func:`animate_cli` take as ``**options``
SCENE_OPTIONS: tuple[str, ...] = tuple(f.name for f in fields(_Options))


@dataclass(frozen=True)
class _Frames:
    """What the animation shows, sampled from one batch item.

    Attributes:
        t: frame times from the start of the animation [s], (F,).
        q, q_des: actual and desired joint positions at those times [rad], (F, n).
        at_q, at_q_des: the pose shown before playing (``at``, default the first frame), (n,).
        tool, tool_des: actual and desired tool-frame paths in the world [m], (S, 3).
    """

    t: Array
    q: Array
    q_des: Array
    at_q: Array
    at_q_des: Array
    tool: Array
    tool_des: Array


def _frames(arm: Arm, result: SimResult, opts: _Options) -> _Frames:
    """Validate ``result`` against ``arm`` and sample it at the animation's frame times."""
    if not isinstance(result, SimResult):
        raise ConfigError("result", "a pdpso.SimResult", type(result).__name__)
    if not result.recorded or result.q_des is None or result.t.size == 0:
        raise ConfigError(
            "result",
            "a SimResult with time series (record=True, >= 1 sample)",
            "no time series" if not result.recorded else "0 samples",
        )
    if result.q.shape[-1] != arm.nq or result.q_des.shape != result.q.shape:
        raise ShapeError(
            "result.q",
            f"(B, T, {arm.nq}) for arm {arm.name!r} (joints {arm.joint_names})",
            result.q.shape,
        )
    if not -result.batch_size <= opts.item < result.batch_size:
        raise ConfigError("item", f"a batch item index in [0, {result.batch_size})", opts.item)
    t = np.asarray(result.t, dtype=float)
    q, q_des = result.q[opts.item], result.q_des[opts.item]
    finite = np.all(np.isfinite(q), axis=1) & np.all(np.isfinite(q_des), axis=1)
    end = int(np.argmin(finite)) if not finite.all() else t.size  # a diverged run: until it blew up
    if end == 0:
        raise ConfigError(
            "result", f"a finite state at t = {t[0]} s in item {opts.item}", "nan/inf"
        )
    t, q, q_des = t[:end], q[:end], q_des[:end]
    if opts.decimate is not None:
        keep = np.arange(0, t.size, int(opts.decimate))
        ft, fq, fq_des = t[keep], q[keep], q_des[keep]
    else:
        ft = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * opts.fps + 1e-9)) + 1) / opts.fps
        fq, fq_des = _interp(ft, t, q), _interp(ft, t, q_des)
    at = t[0] if opts.at is None else float(opts.at)
    if not t[0] <= at <= t[-1]:
        raise ConfigError("at", f"a time in [{t[0]}, {t[-1]}] s", opts.at)
    stride = max(1, -(-t.size // _MAX_TRACE_POINTS))
    path = np.r_[np.arange(0, t.size, stride), t.size - 1]
    return _Frames(
        t=ft - t[0],
        q=fq,
        q_des=fq_des,
        at_q=_interp(np.array([at]), t, q)[0],
        at_q_des=_interp(np.array([at]), t, q_des)[0],
        tool=arm.frame_positions(q[path]),
        tool_des=arm.frame_positions(q_des[path]),
    )


def _interp(at: Array, t: Array, x: Array) -> Array:
    """Linear interpolation of the columns of ``x`` (T, n) sampled at ``t``, at times ``at``."""
    return np.stack([np.interp(at, t, x[:, j]) for j in range(x.shape[1])], axis=1)


# ---------------------------------------------------------------------------------- scene
def _camera(arm: Arm, frames: _Frames, camera: str | Sequence[float]) -> tuple[Array, Array, float]:
    """Orbit centre, camera position [m] (world frame) and radius [m] framing the whole run."""
    data = arm.model.createData()
    pick = np.unique(np.linspace(0, frames.t.size - 1, min(frames.t.size, 200)).astype(int))
    points = [frames.tool, frames.tool_des]
    for q in np.vstack([frames.q[pick], frames.q_des[pick]]):
        pin.framesForwardKinematics(arm.model, data, q)
        points.append(np.array([m.translation for m in data.oMf]))
    p = np.vstack(points)
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre = (lo + hi) / 2
    radius = float(np.linalg.norm(p - centre, axis=1).max())
    radius = 1.1 * radius + 0.05  # links have thickness; frame origins are on their axes
    if isinstance(camera, str) and camera == "auto":
        direction = np.array(CAMERAS["iso"])
        _, s, vt = np.linalg.svd(p - centre, full_matrices=False)
        if s[2] < 0.05 * s[0]:  # a planar motion: look straight at its plane
            direction = vt[2] * np.sign(vt[2] @ direction or 1.0)
            if abs(direction[2]) > 0.95:  # seen from above, the camera's up vector degenerates
                direction = direction + np.array([0.0, -0.35, 0.0])
    elif isinstance(camera, str):
        direction = np.array(CAMERAS[camera])
    else:
        direction = np.asarray(camera, dtype=float)
    direction = direction / np.linalg.norm(direction)
    distance = radius / np.sin(np.radians(_FOV / 2))  # the sphere of that radius fits
    return centre, centre + distance * direction, radius


def _translation(offset: Array) -> Array:
    m = np.eye(4)
    m[:3, 3] = offset
    return m


def _uses_mesh_files(geom: pin.GeometryModel) -> bool:
    return any(Path(o.meshPath).suffix.lower() in _MESH_SUFFIXES for o in geom.geometryObjects)


def _load(
    vis: meshcat.Visualizer,
    arm: Arm,
    geom: pin.GeometryModel,
    name: str,
    rgba: Sequence[float] | None,
) -> MeshcatVisualizer:
    """Put ``geom`` below /meshcat/pdpso/``name`` through Pinocchio's meshcat visualizer.

    ``rgba`` given (the ghost): only moving links, all in that colour. Otherwise mesh files with
    materials of their own are sent whole (:mod:`pdpso.viz.meshes`), the other geometry in the
    URDF's colour (Pinocchio's grey where the URDF gives none).
    """
    geom = geom.copy()
    if rgba is not None:
        for fixed in [o.name for o in geom.geometryObjects if o.parentJoint == 0]:
            geom.removeGeometryObject(fixed)
    files: dict[str, MeshFile] = {}
    for obj in geom.geometryObjects:
        if Path(obj.meshPath).suffix.lower() not in _MESH_SUFFIXES:
            continue
        found = mesh_file(obj.meshPath) if rgba is None else None
        if found is not None:
            files[obj.name] = found
            continue
        # Without the path Pinocchio sends the triangles it loaded (smaller than STL, and the
        # viewer computes their normals: the UR5's STL files carry zero normals and were drawn
        # black), in the URDF's colour. Files with their own materials cannot be made
        # translucent, so only the arm gets them. The loaded triangles are already scaled.
        obj.meshPath = ""
        obj.meshScale = np.ones(3)
    pv = _Visualizer(arm.model, collision_model=None, visual_model=geom)
    pv.files = files
    pv.initViewer(viewer=vis)
    pv.loadViewerModel(
        rootNodeName=f"{ROOT}/{name}", visual_color=None if rgba is None else list(rgba)
    )
    return pv


class _Visualizer(MeshcatVisualizer):
    """Pinocchio's meshcat visualizer, sending the mesh files of ``files`` with their materials.

    Attributes:
        files: geometry object name -> the mesh file to send for it instead.
    """

    files: dict[str, MeshFile] = {}  # noqa: RUF012 - replaced per instance, never mutated

    def loadViewerGeometryObject(  # Pinocchio's name and signature
        self, geometry_object: pin.GeometryObject, geometry_type: Any, color: Any = None
    ) -> None:
        """Send ``files[geometry_object.name]`` if there is one, else what Pinocchio sends."""
        mesh = self.files.get(geometry_object.name)
        if mesh is None or color is not None:
            super().loadViewerGeometryObject(geometry_object, geometry_type, color)
            return
        node = self.viewer[self.getViewerNodeName(geometry_object, geometry_type)]
        mesh.path = node.path
        node.window.send(mesh)


class _PoseRecorder:
    """Stands in for the meshcat viewer while ``MeshcatVisualizer.display`` runs: keeps poses."""

    def __init__(self) -> None:
        self.poses: dict[str, list[Array]] = {}

    def __getitem__(self, name: str) -> _PoseRecorder._Node:
        return _PoseRecorder._Node(self.poses.setdefault(name, []))

    class _Node:
        def __init__(self, sink: list[Array]) -> None:
            self._sink = sink

        def set_transform(self, matrix: Array) -> None:
            self._sink.append(np.array(matrix, dtype=float))


def _tracks(pv: MeshcatVisualizer, qs: Array, progress: str | None = None) -> dict[str, Array]:
    """Transforms (F, 4, 4) of every object of ``pv`` along the configurations ``qs`` (F, n);
    with ``progress``, a bar of that name over the frames once it takes 2 s."""
    from tqdm.auto import tqdm

    viewer, recorder = pv.viewer, _PoseRecorder()
    pv.viewer = recorder
    try:
        for q in tqdm(qs, desc=progress, unit="frame", delay=2.0, disable=progress is None):
            pv.display(q)
    finally:
        pv.viewer = viewer
    return {name: np.stack(poses) for name, poses in recorder.poses.items()}


def _f32(values: Array) -> umsgpack.Ext:
    return umsgpack.Ext(0x17, np.ascontiguousarray(values, dtype=np.float32).tobytes())


class _SetAnimation:
    """A meshcat ``set_animation`` command whose tracks are flat Float32 arrays.

    ``meshcat.animation.Animation`` lowers every key as a ``{"time", "value"}`` map, about four
    times larger; three.js accepts ``times``/``values`` arrays as well.
    """

    def __init__(
        self,
        times: Array,
        transforms: dict[str, Array],
        visible: dict[str, Array],
        play: bool,
        loop: bool,
    ):
        self.times, self.transforms, self.visible = times, transforms, visible
        self.play, self.loop = play, loop

    def lower(self) -> dict[str, Any]:
        tracks: dict[str, list[dict[str, Any]]] = {}
        for path, m in self.transforms.items():
            scale = np.linalg.norm(m[:, :3, :3], axis=1)  # column norms, (F, 3)
            rotations = m[:, :3, :3] / scale[:, None, :]
            quat = np.array([pin.Quaternion(r).coeffs() for r in rotations])  # x, y, z, w
            kinds = [("position", "vector3", m[:, :3, 3]), ("quaternion", "quaternion", quat)]
            if not np.allclose(scale, 1.0):
                kinds.append(("scale", "vector3", scale))
            tracks[path] = [
                {
                    "name": "." + name,
                    "type": kind,
                    "times": _f32(self.times),
                    "values": _f32(values.ravel()),
                }
                for name, kind, values in kinds
            ]
        for path, shown in self.visible.items():  # three.js hides only on `visible === false`
            values = [bool(v) for v in shown]
            tracks.setdefault(path, []).append(
                {"name": ".visible", "type": "bool", "times": _f32(self.times), "values": values}
            )
        animations = [
            {"path": path, "clip": {"fps": 1.0, "name": "default", "tracks": clip}}  # times: s
            for path, clip in tracks.items()
        ]
        return {
            "type": "set_animation",
            "path": "",
            "animations": animations,
            "options": {"play": self.play, "repetitions": float("inf") if self.loop else 1},
        }


def _view(
    vis: meshcat.Visualizer, arm: Arm, frames: _Frames, camera: str | Sequence[float]
) -> float:
    """Background, grid, axes and a camera that frames the whole motion; the framed radius [m]."""
    centre, eye, radius = _camera(arm, frames, camera)
    shift = _translation(-centre)
    vis["/Background"].set_property("top_color", _BACKGROUND[0])
    vis["/Background"].set_property("bottom_color", _BACKGROUND[1])
    vis["/Axes"].set_transform(shift)
    vis[ROOT].set_transform(shift)
    # meshcat's grid is 20 m wide; shrink it to the motion (2 radii, 40 cells). Lines that
    # pass behind the camera also vanish in software WebGL (headless Chromium).
    vis["/Grid"].set_transform(shift @ np.diag([radius / 10] * 3 + [1.0]))
    # The camera sits in meshcat's y-up "rotated" frame: world (x, y, z) is (x, z, -y) there.
    rel = eye - centre
    vis["/Cameras/default/rotated/<object>"].set_property("position", [rel[0], rel[2], -rel[1]])
    return radius


def _ghost_geometry(arm: Arm, opts: _Options, arm_geom: pin.GeometryModel) -> pin.GeometryModel:
    if opts.ghost_geometry == "auto" and opts.geometry == "visual" and _uses_mesh_files(arm_geom):
        collision = _geometry(arm, "collision")
        return collision if collision.ngeoms > 0 else arm_geom
    if opts.ghost_geometry in ("auto", opts.geometry):
        return arm_geom
    return _geometry(arm, opts.ghost_geometry)


def _geometry(arm: Arm, kind: str) -> pin.GeometryModel:
    """``arm.geometry_model(kind)``; a mesh that cannot be found is reported with the folders
    searched for it and the option that adds one."""
    try:
        return arm.geometry_model(kind)
    except URDFError as e:
        raise URDFError(
            e.path,
            f"{e.problem} package:// URIs were looked for in {arm.package_dirs}; add the folder "
            "that holds the package to arm.package_dirs (`pdpso animate --package-dir DIR`)",
        ) from e


def _draw(vis: meshcat.Visualizer, arm: Arm, frames: _Frames, opts: _Options) -> None:
    """Send the whole scene (view, arm, ghost, traces, animation) to ``vis``."""
    tolerance = VISUAL_TOLERANCE * _view(vis, arm, frames, opts.camera)
    geom = _geometry(arm, opts.geometry)
    pv = _load(vis, arm, geom, "arm", None)
    bar = (lambda what: f"animate {what}") if opts.progress else (lambda what: None)
    moving = _moving(vis, _tracks(pv, frames.q, bar("arm")))
    pv.display(frames.at_q)
    visible: dict[str, Array] = {}
    if opts.ghost:
        ghost = _load(vis, arm, _ghost_geometry(arm, opts, geom), "ghost", GHOST_RGBA)
        desired = _tracks(ghost, frames.q_des, bar("ghost"))
        moving |= _moving(vis, desired)
        visible = _ghost_visible(vis, ghost, frames, desired, tolerance)
        ghost.display(frames.at_q_des)
    if opts.traces:
        _traces(vis, frames, tolerance)
    if moving or visible:
        vis.window.send(
            _SetAnimation(frames.t, moving, visible, play=opts.at is None, loop=opts.loop)
        )


def _moving(vis: meshcat.Visualizer, tracks: dict[str, Array]) -> dict[str, Array]:
    """The tracks of the objects that move (fixed links get their one pose from display())."""
    return {vis[name].path.lower(): m for name, m in tracks.items() if not np.allclose(m, m[0])}


def _ghost_visible(
    vis: meshcat.Visualizer,
    ghost: MeshcatVisualizer,
    frames: _Frames,
    desired: dict[str, Array],
    tolerance: float,
) -> dict[str, Array]:
    """Show each link of the ghost only while it is off the arm's by more than ``tolerance``.

    A link's offset bounds how far any point of its geometry is from where the arm's link puts
    it: |ΔR c + Δp| + ‖ΔR‖₂ r over the geometry's bounding sphere (centre c, radius r). Sets
    the visibility at the pose shown first; returns path -> visibility per frame (F,) of the
    links whose visibility changes. ``desired``: the ghost's tracks along ``frames.q_des``.
    """
    spheres = {}
    for obj in ghost.visual_model.geometryObjects:
        obj.geometry.computeLocalAABB()
        name = ghost.getViewerNodeName(obj, pin.GeometryType.VISUAL)
        spheres[name] = (np.asarray(obj.geometry.aabb_center), float(obj.geometry.aabb_radius))

    def shown(actual: dict[str, Array], desired: dict[str, Array]) -> dict[str, Array]:
        out = {}
        for name, (centre, radius) in spheres.items():
            d_rot = actual[name][:, :3, :3] - desired[name][:, :3, :3]
            d_pos = actual[name][:, :3, 3] - desired[name][:, :3, 3]
            offset = np.linalg.norm(d_rot @ centre + d_pos, axis=1)
            out[name] = offset + np.linalg.norm(d_rot, ord=2, axis=(1, 2)) * radius > tolerance
        return out

    first = shown(_tracks(ghost, frames.at_q[None]), _tracks(ghost, frames.at_q_des[None]))
    for name, now in first.items():
        vis[name].set_property("visible", bool(now[0]))
    along = shown(_tracks(ghost, frames.q), desired)
    return {vis[name].path.lower(): v for name, v in along.items() if not np.all(v == v[0])}


def _traces(vis: meshcat.Visualizer, frames: _Frames, tolerance: float) -> None:
    """The desired tool path, and the actual one where it is off by more than ``tolerance``
    (drawn over each other the two lines z-fight, and the blue one would show an error that
    is not there)."""
    desired = frames.tool_des.T.astype(np.float32)
    line = mg.Line(mg.PointsGeometry(desired), mg.LineBasicMaterial(color=DESIRED_COLOR))
    vis[f"{ROOT}/traces/desired"].set_object(line)
    off = np.linalg.norm(frames.tool - frames.tool_des, axis=1) > tolerance
    drawn = np.flatnonzero(off[:-1] | off[1:])  # segments with an end off the desired path
    if drawn.size == 0:
        return
    ends = np.stack([frames.tool[drawn], frames.tool[drawn + 1]], axis=1).reshape(-1, 3)
    segments = mg.LineSegments(
        mg.PointsGeometry(ends.T.astype(np.float32)), mg.LineBasicMaterial(color=ACTUAL_COLOR)
    )
    vis[f"{ROOT}/traces/actual"].set_object(segments)


# ---------------------------------------------------------------------------------- HTML
def _page(arm: Arm, frames: _Frames, opts: _Options) -> str:
    """The self-contained HTML page of the scene (no server)."""
    vis = meshcat.Visualizer(window=_RecordingWindow())
    _draw(vis, arm, frames, opts)
    return vis.static_html()


@strict_keywords
def export_html(
    arm: Arm,
    result: SimResult,
    path: str | Path,
    *,
    item: int = 0,
    fps: float = 30.0,
    decimate: int | None = None,
    camera: str | Sequence[float] = "auto",
    ghost: bool = True,
    traces: bool = True,
    geometry: str = "visual",
    ghost_geometry: str = "auto",
    at: float | None = None,
    loop: bool = True,
    progress: bool = False,
) -> Path:
    """Write a self-contained HTML page that plays the run in real time (no server needed).

    The page embeds meshcat's viewer script, the arm's geometry and the animation;
    it opens offline in any recent browser (it uses ``DecompressionStream``). The viewer's
    "Open Controls" panel has play/pause/reset, a time slider and a playback-speed factor.

    Args:
        arm: the arm the run belongs to (see :func:`arm_for_result`).
        result: a recorded :class:`~pdpso.SimResult`; a diverged item is shown up to its last
            finite sample.
        path: the HTML file to write (atomically: a crash while writing leaves the previous
            file whole).
        item: which batch item to show.
        fps: animation frame rate [1/s]; joint angles are interpolated linearly onto it.
        decimate: instead of ``fps``, use every ``decimate``-th recorded sample as a frame.
        camera: ``"auto"`` (frames the whole motion; a planar motion is seen face-on), a preset
            of :data:`CAMERAS` (``"front"``: from −y, ``"right"``: from +x, ``"top"``, ``"iso"``,
            ...), or a direction (3,) from the centre of the motion towards the camera.
        ghost: draw a translucent green copy of the arm at the desired configuration q_des,
            each link only while it is off the arm's by more than :data:`VISUAL_TOLERANCE`.
        traces: draw the tool frame's desired (green) and actual (blue) paths as lines; the
            actual one only where it is off the desired one by more than
            :data:`VISUAL_TOLERANCE` (closer, the two would z-fight).
        geometry: draw the arm's ``"visual"`` or ``"collision"`` geometry.
        ghost_geometry: geometry of the ghost; ``"auto"`` takes the collision meshes when the
            visual geometry is mesh files (the big visual meshes are sent once, for the arm; an
            arm's collision meshes are usually much smaller), else ``geometry``.
        at: open paused at this time of the run [s] (for stills) instead of playing from the start.
        loop: repeat the animation forever; otherwise it stops on its last frame.
        progress: show a bar over the frames on stderr while they are posed, once that takes
            2 s (a long run of a mesh arm).

    Returns:
        The path written.

    Raises:
        ShapeError: the result's joint count is not the arm's.
        ConfigError: the result has no time series, an option is out of range, or ``path``
            cannot be written.
        UnknownNameError: an unknown camera preset or geometry kind.
    """
    opts = _Options(
        item=item,
        fps=fps,
        decimate=decimate,
        camera=camera,
        ghost=ghost,
        traces=traces,
        geometry=geometry,
        ghost_geometry=ghost_geometry,
        at=at,
        loop=loop,
        progress=progress,
    )
    path = Path(path)
    if path.is_dir() or not path.parent.is_dir():
        raise ConfigError("path", "a file path in an existing folder", str(path))
    page = _page(arm, _frames(arm, result, opts), opts)
    try:
        atomic_write(path, page)  # a crash while writing leaves the old file whole
    except ConfigError as e:  # it names the file; the argument is `path`
        raise ConfigError("path", "a writable file path", f"{path} ({e.got})") from e
    return path
