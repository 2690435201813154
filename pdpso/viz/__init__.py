"""Browser animation of tracking runs with meshcat: a live viewer, or one self-contained HTML file.

The scene holds the arm's URDF geometry (loaded by Pinocchio's ``MeshcatVisualizer`` from the
arm's ``GeometryModel``, meshes resolved through ``arm.package_dirs``; Collada and OBJ files
with their own materials and textures are sent whole, see :mod:`pdpso.viz.meshes`), a
translucent "ghost" of the arm at the desired configuration q_des, and the tool frame's desired
and actual paths as lines; the ghost's links and the actual path show only where they are off
by more than :data:`~pdpso.viz.scene.VISUAL_TOLERANCE`. Every mesh is sent once; the animation
carries one transform track per moving object.

:func:`export_html` needs no server: a recording window keeps the meshcat commands in order and
writes them, with meshcat's viewer script, into one HTML file. Commands larger than 32 kB (meshes,
the animation) are gzip-compressed and inflated by the browser (``DecompressionStream``), which
shrinks mesh text about threefold (sizes in ``docs/design.md``). :func:`show` drives a meshcat
server in a child process that pdpso owns (:class:`MeshcatServer`) and stops it when done; in a
Jupyter kernel it draws that page in the cell instead (:mod:`pdpso.viz.page`).

meshcat 0.3 cannot move the camera's orbit centre, so the whole scene (arm, grid, axes) is shifted
to put the centre of the motion at the origin the camera orbits.
"""

from __future__ import annotations

import contextlib
import json
import time
import webbrowser
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError, PdpsoError, ShapeError, URDFError
from pdpso.files import check_writable
from pdpso.model.arm import Arm, paper_arm
from pdpso.sim.result import SimResult
from pdpso.viz.page import InlinePage, embed, in_notebook
from pdpso.viz.scene import (
    CAMERAS,
    ROOT,
    SCENE_OPTIONS,
    _draw,
    _Frames,
    _frames,
    _Options,
    _page,
    export_html,
)
from pdpso.viz.server import MeshcatServer

__all__ = [
    "CAMERAS",
    "InlinePage",
    "MeshcatServer",
    "animate_cli",
    "arm_for_result",
    "embed",
    "export_html",
    "show",
]


@strict_keywords(options=SCENE_OPTIONS)
def show(
    arm: Arm,
    result: SimResult,
    *,
    server: MeshcatServer | str | None = None,
    block: bool = True,
    duration: float | None = None,
    open_browser: bool = False,
    inline: bool | None = None,
    **options: Any,
) -> MeshcatServer | None:
    """Play the run in a live meshcat viewer (prints the viewer's URL), or inside a notebook.

    In a Jupyter kernel the viewer is drawn in the cell's output instead: the self-contained
    page of :func:`export_html` in an iframe (:class:`InlinePage`), with no server, so it also
    works on a remote kernel and is saved with the notebook. A live server's viewer shows inline
    too: ``viz.show(arm, res, block=False)`` as a cell's last line (a local kernel: the browser
    must reach the server).

    Args:
        arm, result: as for :func:`export_html`.
        server: a :class:`MeshcatServer` to reuse (its scene is replaced; it stays open), the zmq
            URL of a server started elsewhere, or None to start one for this call.
        block: wait (``duration`` seconds, or until Ctrl-C when None), then stop a server this
            call started. With ``block=False`` the server is returned still running; close it.
        duration: how long to block [s].
        open_browser: open the viewer in the default web browser.
        inline: show the scene in the notebook cell (``server``, ``block``, ``duration`` and
            ``open_browser`` then do not apply); None: inline when running in a Jupyter kernel,
            unless a ``server`` or ``block=False`` asks for a live one.
        **options: scene options of :func:`export_html` (``item``, ``fps``, ``camera``, ...).

    Returns:
        The server when ``block`` is False and the viewer is live, else None.

    Raises:
        UnknownOptionError: a keyword that is neither a parameter nor a scene option.
        ConfigError, ShapeError, UnknownNameError: as for :func:`export_html`.
    """
    opts = _Options(**options)
    frames = _frames(arm, result, opts)  # validate before starting anything
    if duration is not None and not (np.isfinite(duration) and duration >= 0):
        raise ConfigError("duration", "None or a finite time >= 0 [s]", duration)
    if inline or (inline is None and server is None and block and in_notebook()):
        _show_inline(arm, frames, opts)
        return None
    if isinstance(server, str):
        srv, stop = MeshcatServer.attach(server), True
    else:
        srv, stop = (MeshcatServer(), True) if server is None else (server, False)
    try:
        vis = srv.visualizer()
        vis[ROOT].delete()  # a reused server keeps the previous run's objects
        _draw(vis, arm, frames, opts)
        print(f"pdpso: meshcat viewer at {srv.url}", flush=True)
        if open_browser:
            webbrowser.open(srv.url, new=2)
        if not block:
            stop = False
            return srv
        _wait(srv, duration)
        return None
    finally:
        if stop:
            srv.close()


def _show_inline(arm: Arm, frames: _Frames, opts: _Options) -> None:
    try:
        from IPython.display import display
    except ImportError as e:
        raise PdpsoError(
            f"show(inline=True) needs IPython: run `pip install ipykernel` ({e})"
        ) from e
    display(InlinePage(_page(arm, frames, opts)))


def _wait(srv: MeshcatServer, duration: float | None) -> None:
    end = np.inf if duration is None else time.monotonic() + duration
    with contextlib.suppress(KeyboardInterrupt):
        while time.monotonic() < end:
            if not srv.alive:
                raise PdpsoError(f"the meshcat server at {srv.url} stopped")
            time.sleep(min(0.2, max(0.0, end - time.monotonic())))


# ---------------------------------------------------------------------------------- results
@strict_keywords
def arm_for_result(
    result: SimResult,
    spec: Mapping[str, Any] | None = None,
    *,
    base: str | Path | None = None,
    urdf: str | Path | None = None,
    package_dirs: Sequence[str | Path] = (),
) -> Arm:
    """The arm a saved result belongs to.

    The arm is described by ``spec`` or else ``result.info["arm"]``: a mapping with ``"robot"``
    (a :data:`pdpso.model.ROBOTS` name) or ``"urdf"`` (a file; relative paths are taken from
    ``base``), and the other fields of :meth:`pdpso.Arm.describe` (rebuilt by
    :meth:`pdpso.Arm.from_description`, variants included). With no description, a 2-joint
    result is taken to be the paper's arm. :meth:`~pdpso.Arm.describe` records absolute paths,
    so a results folder can be moved or copied; a URDF that moved itself is given by ``urdf``.

    Args:
        result: the result, recorded or not (its joint count and names are checked).
        spec: the arm's description; None: ``result.info["arm"]``.
        base: folder that a relative ``"urdf"`` path is taken from; None: the current folder.
        urdf: a URDF file to load instead of the described robot or file (the same arm, moved);
            its meshes are looked for from its own folder and its parents, then as described.
        package_dirs: more folders for resolving ``package://`` mesh URIs, searched before
            those of the description.

    Raises:
        ConfigError: no description and not 2 joints, a malformed description, ``urdf`` is
            not a file, or a ``package_dirs`` entry is not a folder.
        ShapeError: the described arm's joints do not match the result's.
        URDFError: the URDF file is missing (the message names it and the options that help)
            or does not load.
    """
    extra = [Path(d) for d in package_dirs]
    for i, folder in enumerate(extra):
        if not folder.is_dir():
            raise ConfigError(f"package_dirs[{i}]", "an existing folder", str(folder))
    spec = result.info.get("arm") if spec is None else spec
    n = result.q.shape[-1] if result.recorded else len(result.joint_names)
    if not spec and urdf is None:
        if n != 2:
            raise ConfigError(
                "result.info['arm']",
                "a description of the arm ({'robot': name} "
                f"or {{'urdf': path}}) for a {n}-joint result",
                None,
            )
        return _with_package_dirs(paper_arm(), extra, ())
    spec = spec or {}
    if not isinstance(spec, Mapping) or not (spec.get("robot") or spec.get("urdf") or urdf):
        raise ConfigError("arm", "a mapping with a 'robot' name or a 'urdf' path", spec)
    # the joint count is checked below against the result, with a message about the result
    description = {k: v for k, v in spec.items() if k != "nq"}
    recorded = list(description.pop("package_dirs", None) or [])
    if urdf is not None:
        description.pop("robot", None)
        description["urdf"] = str(Path(urdf))
        if not Path(urdf).is_file():
            raise ConfigError("urdf", "an existing URDF file", f"{urdf} (no such file)")
    elif not description.get("robot"):
        path = Path(description["urdf"])
        if not path.is_absolute() and base is not None:
            path = Path(base) / path
        if not path.is_file():
            raise URDFError(
                path,
                "the arm's URDF recorded in the result is not there any more; give its new "
                "place with urdf=... (`pdpso animate --urdf FILE`) and, if its meshes moved "
                "too, their package folders with package_dirs=... (`--package-dir DIR`)",
            )
        description["urdf"] = str(path)
        if recorded:
            description["package_dirs"] = recorded
            recorded = []
    arm = Arm.from_description(description)
    if arm.nq != n:
        raise ShapeError("result", f"{arm.nq} joints like arm {arm.name!r}", f"{n} joints")
    if result.joint_names and list(result.joint_names) != arm.joint_names:
        raise ConfigError(
            "result.joint_names",
            f"the joints of arm {arm.name!r}: {arm.joint_names}",
            result.joint_names,
        )
    return _with_package_dirs(arm, extra, recorded)


def _with_package_dirs(arm: Arm, first: Sequence[Path], last: Sequence[str]) -> Arm:
    """``arm`` searching ``first``, its own folders, then ``last`` for ``package://`` meshes."""
    dirs = [str(d.resolve()) for d in first] + arm.package_dirs + [str(d) for d in last]
    arm.package_dirs = list(dict.fromkeys(dirs))
    return arm


@strict_keywords(options=SCENE_OPTIONS)
def animate_cli(
    result_path: str | Path,
    html: str | Path | None = None,
    *,
    open_browser: bool = False,
    live: bool = False,
    overwrite: bool = False,
    urdf: str | Path | None = None,
    package_dirs: Sequence[str | Path] = (),
    **options: Any,
) -> Path | None:
    """Animate a saved run: the hook behind ``pdpso animate``.

    ``result_path`` is a results folder holding ``result.npz`` (:meth:`SimResult.save`) and,
    optionally, ``summary.json`` with ``{"arm": {"robot": name}}`` or ``{"arm": {"urdf": path}}``
    (a relative path is taken from the folder; ``Arm.describe()`` writes this), or an ``.npz``
    file itself (a ``summary.json`` beside it is read). The summary's ``"arm"`` wins over the
    result's ``info["arm"]`` (see :func:`arm_for_result`). The recorded paths are absolute, so
    the folder may be moved or copied.

    Args:
        result_path: the folder or file.
        html: the HTML file to write; default ``animation.html`` beside ``result.npz``, or
            ``animation_<stem>.html`` beside another ``<stem>.npz``. Its folder is made and
            checked writable before the scene is drawn.
        open_browser: open the page (or the live viewer) in the default browser.
        live: play in a live viewer (:func:`show`, until Ctrl-C) instead of writing a file.
        overwrite: replace ``html`` if it exists (otherwise an existing file is refused).
        urdf: the arm's URDF file, when it is no longer where the result says
            (``--urdf``; see :func:`arm_for_result`).
        package_dirs: more folders for resolving ``package://`` mesh URIs, searched before the
            recorded ones (``--package-dir``, repeatable).
        **options: scene options of :func:`export_html`.

    Returns:
        The HTML path written, or None when played live.

    Raises:
        UnknownOptionError: a keyword that is neither a parameter nor a scene option.
        ConfigError: no result file at ``result_path``, a damaged one, ``html`` given with
            ``live``, ``html`` exists (without ``overwrite``) or cannot be written, or an
            unreadable ``summary.json``, or a bad ``urdf`` or ``package_dirs`` entry.
        URDFError: the recorded URDF file is missing, or a mesh cannot be found (the messages
            name the file and the option that helps).
    """
    source = Path(result_path)
    npz = source / "result.npz" if source.is_dir() else source
    if not npz.is_file():
        raise ConfigError(
            "result_path", "a result .npz file or a folder holding result.npz", str(source)
        )
    if live and html is not None:
        raise ConfigError("html", "no output file when playing live", str(html))
    if not live:
        if html is None:
            name = "animation.html" if npz.name == "result.npz" else f"animation_{npz.stem}.html"
            html = npz.parent / name
        html = Path(html)
        if html.is_dir():
            raise ConfigError("html", "a file path, not a folder", str(html))
        if html.exists() and not overwrite:
            expected = "a new file (overwrite=True, --overwrite, replaces it)"
            raise ConfigError("html", expected, f"{html} (exists)")
        check_writable(html.parent, "html")
    result = SimResult.load(npz)
    summary, spec = npz.parent / "summary.json", None
    if summary.is_file():
        try:
            spec = json.loads(summary.read_text(encoding="utf-8")).get("arm")
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, AttributeError) as e:
            raise ConfigError(
                "summary.json", 'a JSON object like {"arm": {...}}', str(summary)
            ) from e
    arm = arm_for_result(result, spec, base=npz.parent, urdf=urdf, package_dirs=package_dirs)
    if live:
        show(arm, result, open_browser=open_browser, **options)
        return None
    out = export_html(arm, result, html, **options)
    if open_browser:
        webbrowser.open(out.resolve().as_uri(), new=2)
    return out
