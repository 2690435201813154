"""Tests of pdpso.viz: the exported page decoded as the browser decodes it, renders in headless
Chromium, the meshcat server's lifecycle, and bad input."""

from __future__ import annotations

import base64
import dataclasses
import gzip
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import meshcat
import numpy as np
import pytest
import umsgpack
from browser import find_chromium, orange, screenshots

import pdpso
from pdpso import viz
from pdpso.cli import main as cli_main
from pdpso.exceptions import ConfigError, PdpsoError, ShapeError, URDFError
from pdpso.model.robots import PAPER_URDF, robot_data_share
from pdpso.sim import Sampling
from pdpso.viz import page, scene

PROCFS = pytest.mark.skipif(
    not Path("/proc/self/stat").is_file(), reason="process checks read Linux's /proc"
)
CASE1 = pdpso.sim.Sine(amplitude=[1, 1], omega=[1, 1], phase=[0, np.pi / 2])  # q_d = [sin t, cos t]


# ---------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def paper():
    """The paper's case 1 with the PSO gains of Table 1, 10 s."""
    arm = pdpso.paper_arm()
    ctrl = pdpso.ComputedTorque(kp=645.477, kd=43.905)
    res = pdpso.simulate(
        pdpso.Experiment(
            arm=arm, reference=CASE1, t_final=10.0, q0=[0.5, 0], v0=[0.1, 0.1], dt=0.005
        ),
        ctrl,
    )
    return arm, res


def _robot_run(name: str, t_final: float = 10.0):
    arm = pdpso.Arm.from_robot_data(name)
    ref = pdpso.sim.Sine(amplitude=0.3, omega=1.0, n=arm.nq)
    q0 = np.full(arm.nq, 0.2)
    res = pdpso.simulate(
        pdpso.Experiment(
            arm=arm,
            reference=ref,
            t_final=t_final,
            q0=q0,
            dt=0.01,
            check_limits="off",
            sampling=Sampling(rate=None),
        ),
        pdpso.ComputedTorque(100, 20),
    )
    return arm, res


@pytest.fixture(scope="module")
def ur5():
    return _robot_run("ur5")


@pytest.fixture(scope="module")
def panda():
    return _robot_run("panda", t_final=10.0)


ROBOTS = "example-robot-data/robots"
#: real example-robot-data meshes, copied into a package of the test's own: an OBJ with its
#: MTL library (orange), a textured Collada file (JPEG), STL files with and without a URDF colour
MESHES = {
    "trunk.obj": "laikago_description/meshes/trunk.obj",
    "trunk.mtl": "laikago_description/meshes/trunk.mtl",
    "battery.dae": "anymal_c_simple_description/meshes/battery.dae",
    "battery.jpg": "anymal_c_simple_description/meshes/battery.jpg",
    "link0.stl": "panda_description/meshes/collision/link0.stl",
    "link1.stl": "panda_description/meshes/collision/link1.stl",
}
MIXED_URDF = """<?xml version="1.0"?>
<robot name="mixed">
  <link name="base">
    <visual><geometry><mesh filename="package://mixed/meshes/link0.stl"/></geometry></visual>
  </link>
  <link name="body">
    <inertial><origin xyz="0.3 0 0"/><mass value="1.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
    <visual><origin xyz="0.3 0 0"/>
      <geometry><mesh filename="package://mixed/meshes/trunk.obj"/></geometry></visual>
    <visual><origin xyz="0.7 0 0"/>
      <geometry><mesh filename="package://mixed/meshes/battery.dae"/></geometry></visual>
    <visual><origin xyz="0.9 0 0"/>
      <geometry><mesh filename="package://mixed/meshes/link1.stl" scale="0.5 0.5 0.5"/></geometry>
      <material name="red"><color rgba="0.8 0.1 0.1 1"/></material></visual>
  </link>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="body"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="body"/><child link="tool"/>
    <origin xyz="1.0 0 0"/></joint>
</robot>
"""


def _mixed_arm(root: Path) -> tuple[Path, Path]:
    """(URDF file, folder holding the package ``mixed``) below ``root``; the package is not
    among the URDF's own folders and parents."""
    meshes = root / "pkgs" / "mixed" / "meshes"
    meshes.mkdir(parents=True)
    share = robot_data_share() / ROBOTS
    for name, source in MESHES.items():
        shutil.copy(share / source, meshes / name)
    urdf = root / "robot" / "mixed.urdf"
    urdf.parent.mkdir()
    urdf.write_text(MIXED_URDF)
    return urdf, root / "pkgs"


@pytest.fixture(scope="module")
def chromium() -> str:
    return find_chromium()


def _cli(capsys, *argv) -> tuple[int, str, str]:
    """(exit status, stdout, stderr) of ``pdpso argv...`` run in-process; never a traceback."""
    status = cli_main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    return status, out, err


# ---------------------------------------------------------------------------------- helpers
def _commands(html: Path) -> list[dict]:
    """The meshcat commands of an exported page, decoded as its loader script decodes them."""
    out = []
    for zipped, text in re.findall(r'^\[([01]),"([A-Za-z0-9+/=]*)"\]', html.read_text(), re.M):
        data = base64.b64decode(text)
        out.append(umsgpack.unpackb(gzip.decompress(data) if zipped == "1" else data))
    return out


def _f32(values: umsgpack.Ext | list) -> np.ndarray:
    """A track's times or values: flat Float32 arrays, or a list (visibility)."""
    if isinstance(values, list):
        return np.array(values)
    return np.frombuffer(values.data, dtype=np.float32)


def _animation(html: Path) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """path -> track name -> (times, values) of the page's one animation."""
    (anim,) = [c for c in _commands(html) if c["type"] == "set_animation"]
    return {
        a["path"]: {t["name"]: (_f32(t["times"]), _f32(t["values"])) for t in a["clip"]["tracks"]}
        for a in anim["animations"]
    }


def _children() -> set[int]:
    """Live (non-zombie) child processes of this test process."""
    mine = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == os.getpid() and fields[0] != "Z":
            mine.add(int(stat.parent.name))
    return mine


def _gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def _blank(arm, res, path: Path) -> Path:
    """The same view (background, grid, camera) as the export of ``res``, without any arm."""
    vis = meshcat.Visualizer(window=page._RecordingWindow())
    scene._view(vis, arm, scene._frames(arm, res, scene._Options()), "auto")
    path.write_text(vis.static_html())
    return path


def _changed(a: np.ndarray, b: np.ndarray) -> int:
    return int((np.abs(a - b).sum(axis=2) > 60).sum())


def _green(img: np.ndarray) -> int:  # the translucent ghost
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((g - r > 25) & (g - b > 25)).sum())


# ---------------------------------------------------------------------------------- export
@PROCFS
def test_paper_export_is_small_and_needs_no_server(paper, tmp_path):
    arm, res = paper
    before = _children()
    out = viz.export_html(arm, res, tmp_path / "case1.html")
    assert out == tmp_path / "case1.html"
    assert out.stat().st_size < 3e6
    assert _children() == before  # no meshcat server was started


def test_animation_follows_the_run_in_real_time(paper, tmp_path):
    arm, res = paper
    html = viz.export_html(arm, res, tmp_path / "case1.html", fps=30)
    tracks = _animation(html)
    moving = ["link1_0", "link1_1", "link2_0", "link2_1"]  # rods and point masses; not the base
    assert sorted(tracks) == sorted(
        f"/meshcat/pdpso/{body}/visuals/{geom}" for body in ("arm", "ghost") for geom in moving
    )
    times, tip = tracks["/meshcat/pdpso/arm/visuals/link2_1"][".position"]
    np.testing.assert_allclose(times, np.arange(301) / 30, atol=1e-5)  # 10 s at 30 fps, seconds
    q = np.stack([np.interp(times, res.t, res.q[0, :, j]) for j in range(2)], axis=1)
    np.testing.assert_allclose(tip.reshape(-1, 3), arm.frame_positions(q), atol=1e-5)
    # The ghost shows q_d: at t = 0, q_d = (0, 1), so its tip is at (1 + cos 1, 0, sin 1).
    _, ghost_tip = tracks["/meshcat/pdpso/ghost/visuals/link2_1"][".position"]
    np.testing.assert_allclose(ghost_tip[:3], [1 + np.cos(1), 0, np.sin(1)], atol=1e-5)


def test_each_object_is_sent_once(paper, tmp_path):
    arm, res = paper
    commands = _commands(viz.export_html(arm, res, tmp_path / "case1.html"))
    paths = [c["path"] for c in commands if c["type"] == "set_object"]
    assert len(paths) == len(set(paths)) == 5 + 4 + 2  # arm, ghost without the base, 2 traces
    assert sum(c["type"] == "set_animation" for c in commands) == 1


def test_only_an_error_the_view_can_show_is_drawn(paper, tmp_path):
    """The actual path and the ghost's links show only where they are off by more than the
    visual tolerance (0.5 % of the framed radius, ~1 cm here): closer, they would z-fight."""
    arm, res = paper
    on = dataclasses.replace(res, q=res.q_des + 1e-4)  # a tool error of ~0.2 mm
    commands = _commands(viz.export_html(arm, on, tmp_path / "on.html"))
    objects = [c["path"] for c in commands if c["type"] == "set_object"]
    assert "/meshcat/pdpso/traces/desired" in objects
    assert "/meshcat/pdpso/traces/actual" not in objects
    visible = {
        c["path"]: c["value"]
        for c in commands
        if c["type"] == "set_property"
        and c["property"] == "visible"
        and "/ghost/visuals/" in c["path"]
    }
    assert visible == dict.fromkeys((p for p in objects if "/ghost/" in p), False)
    assert not any(".visible" in tracks for tracks in _animation(tmp_path / "on.html").values())
    # case 1 starts 0.5 rad off and catches up within ~0.3 s: the ghost shows, then hides
    html = viz.export_html(arm, res, tmp_path / "case1.html")
    times, shown = _animation(html)["/meshcat/pdpso/ghost/visuals/link2_1"][".visible"]
    assert shown[0] and not shown[-1] and 0.05 < times[np.argmin(shown)] < 1.0
    segments = _set_objects(html)["/meshcat/pdpso/traces/actual"]
    assert segments["object"]["type"] == "LineSegments"


def test_decimate_and_divergence_choose_the_frames(paper, tmp_path):
    arm, res = paper

    def frame_times(html: Path) -> np.ndarray:
        return next(iter(_animation(html).values()))[".position"][0]

    decimated = viz.export_html(arm, res, tmp_path / "a.html", decimate=20)
    np.testing.assert_allclose(frame_times(decimated), res.t[::20], atol=1e-5)
    q = res.q.copy()
    q[0, 1000:] = np.nan  # blew up at t = 5 s: shown until its last finite sample
    diverged = viz.export_html(arm, dataclasses.replace(res, q=q), tmp_path / "b.html")
    assert 4.9 < frame_times(diverged)[-1] < 5.0


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["ur5", "panda"])
def test_mesh_arm_export(robot, ur5, panda, tmp_path):
    arm, res = ur5 if robot == "ur5" else panda
    html = viz.export_html(arm, res, tmp_path / f"{robot}.html")
    assert html.stat().st_size < 15e6
    commands = _commands(html)
    objects = [c for c in commands if c["type"] == "set_object"]
    assert len({c["path"] for c in objects}) == len(objects)
    collada = [c for c in objects if c["object"]["object"].get("format") == "dae"]
    assert len(collada) == arm.geometry_model("visual").ngeoms  # each visual mesh file once
    assert all("/arm/" in c["path"] for c in collada)  # the ghost does not resend them
    assert any("/ghost/" in path for path in _animation(html))


def _set_objects(html: Path) -> dict[str, dict]:
    """meshcat path -> the object of its set_object command."""
    return {c["path"]: c["object"] for c in _commands(html) if c["type"] == "set_object"}


def _short_run(arm: pdpso.Arm) -> pdpso.SimResult:
    ref = pdpso.sim.Sine(amplitude=0.5, omega=1.0, n=arm.nq)
    return pdpso.simulate(
        pdpso.Experiment(
            arm=arm,
            reference=ref,
            t_final=1.0,
            dt=0.01,
            check_limits="off",
            sampling=Sampling(rate=None),
        ),
        pdpso.ComputedTorque(100, 20),
    )


@pytest.mark.slow
def test_panda_keeps_the_materials_of_its_collada_meshes(panda, tmp_path):
    """Panda's visual meshes are Collada files with Phong effects (white and dark grey parts)
    and no images: each is embedded whole, with no material to override its own."""
    arm, res = panda
    objects = _set_objects(viz.export_html(arm, res, tmp_path / "panda.html"))
    diffuse = set()
    for geom in arm.geometry_model("visual").geometryObjects:
        obj = objects[f"/meshcat/pdpso/arm/visuals/{geom.name}"]
        assert obj["object"]["type"] == "_meshfile_object" and obj["object"]["format"] == "dae"
        assert obj["object"]["data"] == Path(geom.meshPath).read_text(encoding="utf-8")
        assert obj["materials"] == [] and obj["object"]["resources"] == {}
        diffuse |= set(re.findall(r'<color sid="diffuse">([^<]*)<', obj["object"]["data"]))
    assert {"1 1 1 1", "0.2509804 0.2509804 0.2509804 1"} <= diffuse


def test_mesh_colours_come_from_the_file_then_the_urdf(tmp_path):
    urdf, pkgs = _mixed_arm(tmp_path)
    arm = pdpso.Arm.from_urdf(urdf, package_dirs=[pkgs])
    html = viz.export_html(arm, _short_run(arm), tmp_path / "mixed.html")
    objects = _set_objects(html)
    meshes = pkgs / "mixed" / "meshes"
    sent = {}
    for geom in arm.geometry_model("visual").geometryObjects:
        key = Path(geom.meshPath).name + ("@red" if geom.overrideMaterial else "")
        sent[key] = objects[f"/meshcat/pdpso/arm/visuals/{geom.name}"]
    obj = sent["trunk.obj"]["object"]  # with its MTL library: orange
    assert obj["format"] == "obj" and obj["mtl_library"] == (meshes / "trunk.mtl").read_text()
    assert "Kd 1.0 0.423529411765 0.0392156862745" in obj["mtl_library"]
    obj = sent["battery.dae"]["object"]  # the texture embedded, as the file names it
    jpeg = base64.b64encode((meshes / "battery.jpg").read_bytes()).decode()
    assert obj["resources"] == {"battery.jpg": f"data:image/jpeg;base64,{jpeg}"}
    # no colour of their own: the URDF's, else Pinocchio's grey (0.9)
    assert [m["color"] for m in sent["link1.stl@red"]["materials"]] == [0xCC1919]
    assert [m["color"] for m in sent["link0.stl"]["materials"]] == [0xE5E5E5]
    assert str(tmp_path) not in html.read_text()  # nothing is left to load from the disk
    # An MTL library that is missing leaves the URDF's colour; a missing image is an error.
    (meshes / "trunk.mtl").unlink()
    objects = _set_objects(viz.export_html(arm, _short_run(arm), tmp_path / "no-mtl.html"))
    assert sum(o["object"].get("format") == "obj" for o in objects.values()) == 0
    (meshes / "battery.jpg").unlink()
    with pytest.raises(URDFError, match=r"battery\.dae.*'battery\.jpg'"):
        viz.export_html(arm, _short_run(arm), tmp_path / "no-jpg.html")


def test_a_moved_results_folder_still_animates(tmp_path, capsys):
    urdf, pkgs = _mixed_arm(tmp_path)
    status, _, err = _cli(
        capsys,
        "simulate",
        "--urdf",
        urdf,
        "--package-dir",
        pkgs,
        "--t-final",
        0.5,
        "--dt",
        0.001,
        "--no-figures",
        "--out",
        tmp_path / "A",
    )
    assert status == 0, err
    moved = tmp_path / "B"
    shutil.move(tmp_path / "A", moved)
    status, out, err = _cli(capsys, "animate", moved)
    assert status == 0, err
    html = moved / "animation.html"
    assert out.strip() == f"wrote {html}" and str(tmp_path) not in html.read_text()
    assert sum(o["object"].get("format") == "obj" for o in _set_objects(html).values()) == 1
    # The mesh package moved: the error names the mesh and the option; --package-dir finds it.
    elsewhere = tmp_path / "elsewhere"
    shutil.move(pkgs, elsewhere)
    status, _, err = _cli(capsys, "animate", moved, "--overwrite")
    assert status == 2 and "package://mixed/meshes/" in err and "--package-dir DIR" in err
    status, _, err = _cli(capsys, "animate", moved, "--overwrite", "--package-dir", elsewhere)
    assert status == 0, err
    # The URDF moved: the error names the recorded path and the options; --urdf gives the new.
    new = tmp_path / "robot2" / "mixed.urdf"
    new.parent.mkdir()
    shutil.move(urdf, new)
    status, _, err = _cli(capsys, "animate", moved, "--overwrite", "--package-dir", elsewhere)
    assert status == 2 and str(urdf.resolve()) in err, err
    assert "--urdf FILE" in err and "--package-dir DIR" in err
    argv = ["animate", moved, "--overwrite", "--urdf", new, "--package-dir", elsewhere]
    status, _, err = _cli(capsys, *argv)
    assert status == 0, err
    for option, value in (("--package-dir", tmp_path / "none"), ("--urdf", tmp_path / "x.urdf")):
        status, _, err = _cli(capsys, "animate", moved, "--overwrite", option, value)
        assert status == 2 and err.startswith(f"pdpso: error: {option}") and value.name in err


# ---------------------------------------------------------------------------------- browser
@pytest.mark.slow
def test_browser_draws_the_arm_and_plays(paper, chromium, tmp_path):
    arm, res = paper
    pages = {
        "blank": (_blank(arm, res, tmp_path / "blank.html"), 4000),
        "t0": (viz.export_html(arm, res, tmp_path / "t0.html", at=0.0), 4000),
        "bare": (viz.export_html(arm, res, tmp_path / "bare.html", at=0.0, ghost=False), 4000),
        "t2": (viz.export_html(arm, res, tmp_path / "t2.html", at=2.0), 4000),
        "playing": (viz.export_html(arm, res, tmp_path / "playing.html"), 3000),
    }
    shot = screenshots(chromium, pages, tmp_path)
    assert orange(shot["blank"]) == 0 and _green(shot["blank"]) == 0
    assert _changed(shot["t0"], shot["blank"]) > 2000  # the arm, its ghost and the traces
    assert orange(shot["t0"]) > 50  # the point masses
    # At t = 0 the ghost, at q_d(0) = (0, 1), is off the arm, at q(0) = (0.5, 0).
    assert _green(shot["t0"]) > _green(shot["bare"]) + 300
    assert _changed(shot["t2"], shot["t0"]) > 500  # the arm moved
    # The playing page starts at t = 0 and shows a later pose once virtual time has run.
    assert _changed(shot["playing"], shot["t0"]) > 500


@pytest.mark.slow
def test_browser_draws_a_mesh_arm(ur5, chromium, tmp_path):
    arm, res = ur5
    pages = {
        "blank": (_blank(arm, res, tmp_path / "blank.html"), 6000),
        "ur5": (viz.export_html(arm, res, tmp_path / "ur5.html", at=0.0), 6000),
    }
    shot = screenshots(chromium, pages, tmp_path)
    assert _changed(shot["ur5"], shot["blank"]) > 5000
    assert _green(shot["ur5"]) > 500  # the ghost: q_d(0) = 0, q(0) = 0.2 rad per joint


def _blue(img: np.ndarray) -> int:  # the actual tool path, rgb (31, 119, 180)
    return int((np.abs(img - [31, 119, 180]).sum(axis=2) < 60).sum())


@pytest.mark.slow
def test_browser_shows_only_the_error_that_is_there(ur5, chromium, tmp_path):
    """A UR5 on its reference to 1e-5 rad (a tool error of about 10 µm, far below a pixel)
    shows no blue path and no ghost on the arm: the coincident lines and meshes would z-fight
    (a blue arc, green speckles). 0.15 rad off on the first joint, both show."""
    arm, res = ur5
    pages = {}
    for name, error in (("on", -1e-5), ("off", [0.15, 0, 0, 0, 0, 0])):
        run = dataclasses.replace(res, q=res.q_des + error)
        pages[name] = (viz.export_html(arm, run, tmp_path / f"{name}.html", at=2.0), 6000)
    shot = screenshots(chromium, pages, tmp_path)
    # the arm and the grid have no pixel of either colour but meshcat's green y axis (~70)
    assert _blue(shot["on"]) < 10  # 55 when the whole actual path was drawn
    assert _green(shot["on"]) < 800  # the desired path (~250); the ghost's speckles ~4 500
    assert _blue(shot["off"]) > 30 and _green(shot["off"]) > 2000


def _dark(img: np.ndarray) -> int:  # dark grey, as Panda's joint rings
    return int(((img.max(axis=2) < 90) & (np.ptp(img, axis=2) < 20)).sum())


def _red(img: np.ndarray) -> int:  # the URDF's red, rgba (0.8, 0.1, 0.1)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r > 110) & (r - g > 80) & (np.abs(g - b) < 25)).sum())


@pytest.mark.slow
def test_browser_draws_mesh_files_in_their_colours(panda, chromium, tmp_path):
    arm, res = panda
    mixed_urdf, pkgs = _mixed_arm(tmp_path)
    mixed = pdpso.Arm.from_urdf(mixed_urdf, package_dirs=[pkgs])
    bare = {"at": 0.0, "ghost": False, "traces": False}
    pages = {
        "visual": (viz.export_html(arm, res, tmp_path / "visual.html", **bare), 8000),
        "collision": (
            viz.export_html(arm, res, tmp_path / "collision.html", geometry="collision", **bare),
            8000,
        ),
        "mixed": (viz.export_html(mixed, _short_run(mixed), tmp_path / "mixed.html", **bare), 6000),
    }
    shot = screenshots(chromium, pages, tmp_path)
    # Panda's Collada effects: dark grey rings, which its uniform grey collision meshes lack
    assert _dark(shot["visual"]) > _dark(shot["collision"]) + 500
    assert orange(shot["mixed"]) > 2000  # the OBJ file's MTL colour
    assert _red(shot["mixed"]) > 200  # the URDF's colour of an STL file


# ---------------------------------------------------------------------------------- server
@PROCFS
def test_show_blocking_stops_its_server(paper, capsys):
    arm, res = paper
    before = _children()
    viz.show(arm, res, duration=0.2)
    url = re.search(r"http://127\.0\.0\.1:\d+/static/", capsys.readouterr().out).group(0)
    assert _children() == before
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(url, timeout=5)


@PROCFS
def test_show_nonblocking_serves_until_closed(paper):
    arm, res = paper
    srv = viz.show(arm, res, block=False)
    try:
        assert srv.alive and srv.pid in _children()
        assert b"MeshCat" in urllib.request.urlopen(srv.url, timeout=5).read()
        assert f'<iframe src="{srv.url}"' in srv._repr_html_()  # inline in a notebook cell
        assert viz.show(arm, res, server=srv, block=False, at=1.0) is srv  # reused
        viz.show(arm, res, server=srv.zmq_url, duration=0)  # attached: left running
        assert srv.alive
    finally:
        srv.close()
    assert not srv.alive and srv.pid not in _children()
    with pytest.raises(urllib.error.URLError):
        urllib.request.urlopen(srv.url, timeout=5)


@PROCFS
def test_taken_port_range_is_a_clear_error():
    held = []
    try:
        for start in range(7600, 7900, 3):  # three consecutive free ports, held open
            socks = []
            for port in range(start, start + 3):
                s = socket.socket()
                try:
                    s.bind(("127.0.0.1", port))
                except OSError:
                    s.close()
                    break
                s.listen()
                socks.append(s)
            held += socks
            if len(socks) == 3:
                break
        before = _children()
        with pytest.raises(PdpsoError, match=f"web_ports: every port in {start}–{start + 2}"):
            viz.MeshcatServer(web_ports=range(start, start + 3))
        assert _children() == before
    finally:
        for s in held:
            s.close()


@pytest.mark.slow
@PROCFS
@pytest.mark.parametrize("ending", ["exit", "kill"])
def test_server_ends_with_its_program(ending):
    script = (
        "import os, signal\n"
        "from pdpso import viz\n"
        "srv = viz.MeshcatServer()\n"
        "print(srv.pid, flush=True)\n"
        + ("os.kill(os.getpid(), signal.SIGKILL)\n" if ending == "kill" else "")
    )
    env = {**os.environ, "PYTHONPATH": str(Path(pdpso.__file__).parents[1])}
    run = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=60
    )
    assert run.returncode == (-signal.SIGKILL if ending == "kill" else 0), run.stderr
    pid = int(run.stdout.split()[0])
    deadline = time.monotonic() + 10
    while not _gone(pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _gone(pid)


# ---------------------------------------------------------------------------------- bad input
def test_joint_count_mismatch(paper, ur5, tmp_path):
    with pytest.raises(ShapeError, match=r"result\.q.*'ur5'"):
        viz.export_html(ur5[0], paper[1], tmp_path / "x.html")
    with pytest.raises(ShapeError):
        viz.show(ur5[0], paper[1], duration=0)
    assert not (tmp_path / "x.html").exists()


def test_result_without_samples(paper, tmp_path):
    arm, res = paper
    unrecorded = pdpso.simulate(
        pdpso.Experiment(arm=arm, reference=CASE1, t_final=0.1, dt=0.01),
        pdpso.ComputedTorque(100, 20),
        record=False,
    )
    with pytest.raises(ConfigError, match=r"result: .*no time series"):
        viz.export_html(arm, unrecorded, tmp_path / "x.html")
    empty = dataclasses.replace(
        res, t=np.empty(0), q=np.empty((1, 0, 2)), q_des=np.empty((1, 0, 2))
    )
    with pytest.raises(ConfigError, match=r"result: .*0 samples"):
        viz.export_html(arm, empty, tmp_path / "x.html")


@pytest.mark.parametrize("where", ["missing folder", "a folder", "unwritable"])
def test_unwritable_path(paper, tmp_path, where):
    arm, res = paper
    path = {
        "missing folder": tmp_path / "no" / "x.html",
        "a folder": tmp_path,
        "unwritable": Path("/proc/pdpso-viz-test.html"),
    }[where]
    with pytest.raises(ConfigError) as info:
        viz.export_html(arm, res, path)
    assert info.value.name == "path" and str(path) in str(info.value)


@pytest.mark.parametrize(
    "option",
    [
        {"fps": 0},
        {"decimate": 0},
        {"camera": "nowhere"},
        {"camera": [0, 0, 0]},
        {"at": 11.0},
        {"item": 1},
        {"geometry": "mesh"},
        {"ghost_geometry": "mesh"},
    ],
)
def test_bad_options(paper, tmp_path, option):
    arm, res = paper
    (name,) = option
    with pytest.raises(PdpsoError, match=name.split("_")[0]):
        viz.export_html(arm, res, tmp_path / "x.html", **option)


# ---------------------------------------------------------------------------------- results
def test_arm_for_result(paper, ur5, tmp_path):
    # simulate() records Arm.describe() in info["arm"]; it survives save/load.
    loaded = pdpso.SimResult.load(ur5[1].save(tmp_path / "ur5.npz"))
    assert viz.arm_for_result(loaded).joint_names == ur5[0].joint_names
    assert viz.arm_for_result(loaded).tool_frame == ur5[0].tool_frame
    assert viz.arm_for_result(paper[1]).urdf_path == PAPER_URDF
    bare = dataclasses.replace(paper[1], info={})
    assert viz.arm_for_result(bare).name == "two_link_arm"  # 2 joints, nothing recorded
    with pytest.raises(ConfigError, match="6-joint"):
        viz.arm_for_result(dataclasses.replace(ur5[1], info={}))
    with pytest.raises(ShapeError):
        viz.arm_for_result(paper[1], {"robot": "ur5"})
    relative = viz.arm_for_result(paper[1], {"urdf": PAPER_URDF.name}, base=PAPER_URDF.parent)
    assert relative.urdf_path == PAPER_URDF
    with pytest.raises(ConfigError, match="'robot' name or a 'urdf' path"):
        viz.arm_for_result(paper[1], {"name": "what"})


def test_animate_cli_reads_a_results_folder(paper, tmp_path):
    res = dataclasses.replace(paper[1], info={})  # the summary alone names the arm
    folder = tmp_path / "case1"
    folder.mkdir()
    res.save(folder / "result.npz")
    (folder / "summary.json").write_text(json.dumps({"arm": {"urdf": str(PAPER_URDF)}}))
    out = viz.animate_cli(folder, html=tmp_path / "case1.html", at=1.0)
    assert out == tmp_path / "case1.html" and out.stat().st_size > 0
    assert viz.animate_cli(folder / "result.npz") == folder / "animation.html"
    res.save(folder / "case2.npz")
    assert viz.animate_cli(folder / "case2.npz") == folder / "animation_case2.html"
    assert (folder / "animation.html").is_file() and (folder / "animation_case2.html").is_file()
    with pytest.raises(ConfigError, match="result_path"):
        viz.animate_cli(tmp_path / "nothing-here")
    with pytest.raises(ConfigError, match="html"):
        viz.animate_cli(folder, html=tmp_path / "x.html", live=True)


def test_arm_for_result_keeps_the_arms_variants():
    """The saved description is rebuilt by Arm.from_description, variants included."""
    arm = pdpso.paper_arm().perturbed(payload=0.7).with_locked({"joint2": 0.3})
    res = pdpso.simulate(pdpso.Experiment(arm=arm, t_final=0.05), pdpso.ComputedTorque(100, 20))
    again = viz.arm_for_result(res)
    assert again.joint_names == ["joint1"] and again.locked_joints == {"joint2": 0.3}
    np.testing.assert_allclose(again.gravity([0.2]), arm.gravity([0.2]), rtol=1e-14)


def _without_uuids(html: Path) -> str:
    """A page's commands with meshcat's time-based object ids taken out (two exports of one
    scene differ only in those)."""

    def plain(x):
        if isinstance(x, dict):
            return {k: plain(v) for k, v in x.items()}
        if isinstance(x, list):
            return [plain(v) for v in x]
        return (x.type, x.data) if isinstance(x, umsgpack.Ext) else x

    uuid = r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}"
    return re.sub(uuid, "-", repr(plain(_commands(html))))


def test_animate_on_the_command_line_takes_the_scene_options(paper, tmp_path, capsys):
    """`pdpso animate --fps/--camera/--at` are export_html's fps, camera and at: the page is the
    one the API writes with them, and another than without them."""
    from pdpso.cli.main import main

    folder = tmp_path / "case1"
    folder.mkdir()
    res = dataclasses.replace(paper[1], info={})
    res.save(folder / "result.npz")
    (folder / "summary.json").write_text(json.dumps({"arm": {"urdf": str(PAPER_URDF)}}))
    plain = _without_uuids(viz.animate_cli(folder, html=tmp_path / "plain.html"))
    for options, argv in (
        ({"fps": 10.0, "camera": "top"}, ["--fps", "10", "--camera", "top"]),
        ({"camera": [1.0, -1.0, 0.5]}, ["--camera", "1,-1,0.5"]),
        ({"at": 1.5}, ["--at", "1.5"]),
    ):
        want = viz.animate_cli(folder, html=tmp_path / "api.html", overwrite=True, **options)
        cli = tmp_path / "cli.html"
        assert main(["animate", str(folder), "--html", str(cli), "--overwrite", *argv]) == 0
        assert _without_uuids(cli) == _without_uuids(want) != plain, argv
    bad = ["animate", str(folder), "--camera", "sideways", "--html", str(tmp_path / "x.html")]
    assert main(bad) == 2
    assert "camera preset 'sideways'" in capsys.readouterr().err


def test_a_long_export_shows_its_progress(paper, tmp_path, capsys, monkeypatch):
    """export_html(progress=True) shows a bar over the frames it poses (after 2 s; tqdm's delay
    is set to 0 here); without it, nothing."""
    import tqdm.auto

    arm, res = pdpso.paper_arm(), paper[1]
    viz.export_html(arm, res, tmp_path / "quiet.html")
    assert capsys.readouterr().err == ""
    real = tqdm.auto.tqdm
    monkeypatch.setattr(tqdm.auto, "tqdm", lambda *a, **k: real(*a, **{**k, "delay": 0}))
    viz.export_html(arm, res, tmp_path / "loud.html", progress=True, fps=10.0)
    err = capsys.readouterr().err.replace("\r", "\n")
    assert "animate arm: 100%" in err and "animate ghost: 100%" in err, err
