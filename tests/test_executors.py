"""Executors change where chunks run, never the numbers (pdpso.tuning.executors), and arms travel to
workers as URDF text (Arm pickling).

The process and Dask tests start real workers: a pool of 2 spawned processes and a 2-worker
``LocalCluster``; the destructive ones (a worker killed mid-run, Ctrl-C) start their own.
"""

from __future__ import annotations

import copy
import http.server
import io
import multiprocessing
import multiprocessing.resource_tracker
import os
import pickle
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import pdpso
from pdpso.model.robots import ROBOTS, robot_data_share
from pdpso.tuning import executors
from pdpso.tuning.executors import (
    ExecutorError,
    MissingDependencyError,
    ProcessExecutor,
    get_executor,
)
from pdpso.tuning.executors.probe import _probe, _ProbeTask, _simulate_chunk


def _load(name: str, **kwargs) -> pdpso.Arm:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Panda's mimic finger, locked on purpose
        return pdpso.Arm.from_robot_data(name, **kwargs)


@pytest.fixture(scope="module")
def ur5() -> pdpso.Arm:
    return _load("ur5")


@pytest.fixture(scope="module")
def experiment(ur5) -> pdpso.Experiment:
    """UR5's default task for 0.2 s, sampled at 500 Hz, against a heavier plant."""
    return pdpso.Experiment(
        ur5,
        plant=ur5.perturbed(payload=2.0, mass_scale=0.9),
        disturbance=pdpso.sim.SineDisturbance(0.5, omega=3.0),
        t_final=0.2,
    )


@pytest.fixture(scope="module")
def gains() -> np.ndarray:
    """12 UR5 gain sets (12, 12): Kp [1/s²] then Kd [1/s] per joint."""
    rng = np.random.default_rng(7)
    return rng.uniform([100.0] * 6 + [10.0] * 6, [2000.0] * 6 + [80.0] * 6, (12, 12))


@pytest.fixture(scope="module")
def processes():
    with get_executor("processes", workers=2) as ex:
        yield ex


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
    ) as c:
        yield c


@pytest.fixture(scope="module")
def client(cluster):
    distributed = pytest.importorskip("distributed")
    with distributed.Client(cluster, set_as_default=False) as c:
        yield c


@pytest.fixture(scope="module")
def dask(client):
    with get_executor(client) as ex:
        yield ex


# ------------------------------------------------------------------------------ arms
def _same_dynamics(a: pdpso.Arm, b: pdpso.Arm) -> bool:
    rng = np.random.default_rng(3)
    q, v, x = rng.uniform(-1.0, 1.0, (3, 5, a.nq))
    return (
        np.array_equal(a.mass_matrix(q), b.mass_matrix(q))
        and np.array_equal(a.forward_dynamics(q, v, x), b.forward_dynamics(q, v, x))
        and np.array_equal(a.inverse_dynamics(q, v, x), b.inverse_dynamics(q, v, x))
    )


def _classes(data: bytes) -> set[str]:
    """The modules whose classes or functions a pickle loads."""
    seen: set[str] = set()

    class Recording(pickle.Unpickler):
        def find_class(self, module: str, name: str):
            seen.add(module)
            return super().find_class(module, name)

    Recording(io.BytesIO(data)).load()
    return seen


ARMS = {
    "paper": lambda: pdpso.paper_arm(),
    "ur5": lambda: _load("ur5"),
    "panda": lambda: _load("panda"),
    # finger 2 mimics finger 1: locked by the loader, not by the caller
    "panda, mimic finger": lambda: _load("panda", locked_joints=["panda_finger_joint1"]),
    "ur5, perturbed": lambda: _load("ur5").perturbed(payload=2.0, mass_scale=0.9),
    "panda, locked then perturbed": lambda: (
        _load("panda").with_locked({"panda_joint7": 0.3}).perturbed(payload=1.0)
    ),
    "ur5, its tool frame locked away": lambda: _load("ur5", inertia="balance").with_locked(
        ["wrist_3_joint"]
    ),
}


@pytest.mark.parametrize("which", list(ARMS))
def test_an_arm_round_trips_through_pickle(which):
    arm = ARMS[which]()
    data = pickle.dumps(arm)
    back = pickle.loads(data)
    assert _same_dynamics(arm, back)
    assert back.describe() == arm.describe()
    assert (back.tool_frame, back.locked_joints) == (arm.tool_frame, arm.locked_joints)
    assert np.array_equal(back.home, arm.home)
    assert back.srdf_path == arm.srdf_path and back.urdf_path == arm.urdf_path
    # plain data, no Pinocchio object: the URDF text and a few numbers
    assert not any(module.startswith("pinocchio") for module in _classes(data))
    assert len(data) < 2 * len(arm._urdf_xml)


def test_an_arm_unpickles_without_its_files(tmp_path):
    """A worker on another machine has neither the URDF nor the SRDF: the SRDF's home pose and
    end effector travel as values."""
    robots = robot_data_share() / "example-robot-data" / "robots"
    urdf, srdf = tmp_path / "panda.urdf", tmp_path / "panda.srdf"
    shutil.copy(robots / ROBOTS["panda"].urdf, urdf)
    shutil.copy(robots / "panda_description" / "srdf" / "panda.srdf", srdf)
    arm = pdpso.Arm.from_urdf(urdf, locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    assert arm.srdf_path == srdf and arm.tool_frame == "panda_hand_tcp"
    assert arm.home[3] == pytest.approx(-2.35619)  # the SRDF's "default" group state
    data = pickle.dumps(arm)
    urdf.unlink()
    srdf.unlink()
    back = pickle.loads(data)
    assert _same_dynamics(arm, back)
    assert back.describe() == arm.describe()
    assert back.tool_frame == "panda_hand_tcp" and np.array_equal(back.home, arm.home)


def test_an_arm_built_from_a_model_refuses_to_pickle():
    arm = pdpso.Arm(pin.buildModelFromUrdf(str(pdpso.model.robots.PAPER_URDF)), name="bare")
    with pytest.raises(pdpso.ConfigError, match="worker processes") as err:
        pickle.dumps(arm)
    text = str(err.value)
    assert "'bare'" in text and "worker processes" in text and "URDF" in text
    # copies still work without pickling: perturbed() copies the arm
    heavier = arm.perturbed(payload=1.0)
    assert copy.copy(arm).model is arm.model and heavier.model is not arm.model
    assert copy.deepcopy(arm).model is not arm.model


def test_a_model_changed_after_loading_is_refused_on_the_worker():
    arm = pdpso.paper_arm()
    arm.model.inertias[1] = pin.Inertia.Random()  # the escape hatch, not a variant
    with pytest.raises(pdpso.ConfigError, match="changed after loading"):
        pickle.loads(pickle.dumps(arm))


def test_an_experiment_pickles_and_simulates_bit_for_bit(experiment, gains):
    back = pickle.loads(pickle.dumps(experiment))
    ctrl = pdpso.ComputedTorque(gains[:3, :6], gains[:3, 6:])
    a, b = pdpso.simulate(experiment, ctrl), pdpso.simulate(back, ctrl)
    for name in ("sq_error", "q", "v", "tau"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert back.to_dict() == experiment.to_dict()


def test_a_batch_item_does_not_depend_on_its_companions(experiment, gains):
    """Why executors cannot change the numbers: 12 gain sets at once = 5 + 7."""
    whole = _simulate_chunk(experiment, gains)
    parts = np.vstack(
        [_simulate_chunk(experiment, gains[:5]), _simulate_chunk(experiment, gains[5:])]
    )
    assert np.all(np.isfinite(whole)) and np.array_equal(whole, parts)


# ------------------------------------------------------------------------------ map
def test_local_runs_in_this_process_without_pickling():
    shared = object()  # does not pickle: nothing is pickled
    with get_executor("local") as ex:
        assert ex.workers == 1
        reports = ex.map(_probe, shared, [_ProbeTask(i) for i in range(3)])
    assert [r.value for r in reports] == [0, 1, 2]
    assert {(r.pid, r.shared_id) for r in reports} == {(os.getpid(), id(shared))}


@pytest.mark.slow
@pytest.mark.parametrize("where", ["processes", "dask"])
def test_map_gives_the_loop_s_numbers(where, request, experiment, gains):
    ex = request.getfixturevalue(where)
    assert ex.workers == 2
    chunks = [gains[:5], gains[5:9], gains[9:]]
    got = ex.map(_simulate_chunk, experiment, chunks)
    assert len(got) == 3
    assert np.array_equal(np.vstack(got), _simulate_chunk(experiment, gains))
    assert ex.map(_simulate_chunk, experiment, []) == []


@pytest.mark.slow
@pytest.mark.parametrize("where", ["processes", "dask"])
def test_shared_is_unpickled_once_per_worker(where, request, experiment):
    ex = request.getfixturevalue(where)
    other = [experiment, experiment.replace(t_final=0.1)]
    seen: dict[int, set] = {}
    for shared in (experiment, experiment, other, experiment):
        for r in ex.map(_probe, shared, [_ProbeTask(i, sleep=0.05) for i in range(4)]):
            seen.setdefault(r.pid, set()).add((shared is other, r.shared_id, r.shared_loads))
    assert len(seen) >= 1
    for pid, entries in seen.items():
        ids = {(is_other, i) for is_other, i, _ in entries}
        # one object per shared value and process, across maps (experiment, other, experiment)
        assert len({i for o, i in ids if not o}) == 1, (pid, entries)
        assert len({i for o, i in ids if o}) <= 1, (pid, entries)
        loads = sorted({n for _, _, n in entries})
        assert loads[-1] - loads[0] <= 1, (pid, entries)  # at most `other` was loaded since


@pytest.mark.slow
@pytest.mark.parametrize("where", ["local", "processes", "dask"])
def test_an_error_in_fn_is_raised_as_itself(where, request):
    ex = get_executor("local") if where == "local" else request.getfixturevalue(where)
    tasks = [_ProbeTask(0), _ProbeTask(error="gain set 3 is not a gain set")]
    with pytest.raises(ValueError) as err:
        ex.map(_probe, None, tasks)
    assert type(err.value) is ValueError and str(err.value) == "gain set 3 is not a gain set"
    assert [r.value for r in ex.map(_probe, None, [_ProbeTask(5)])] == [5]  # still usable


@pytest.mark.slow
@pytest.mark.parametrize("where", ["processes", "dask"])
def test_a_pdpso_error_keeps_its_type_message_and_fields(where, request, experiment, gains):
    """pdpso's errors do not unpickle by themselves (their __init__ takes the fields)."""
    with pytest.raises(pdpso.ConfigError) as here:
        _simulate_chunk(experiment, gains[:2, :11])
    ex = request.getfixturevalue(where)
    with pytest.raises(pdpso.ConfigError) as there:
        ex.map(_simulate_chunk, experiment, [gains[:2], gains[:2, :11]])
    assert type(there.value) is type(here.value) and str(there.value) == str(here.value)
    assert (there.value.name, there.value.expected) == (here.value.name, here.value.expected)
    assert any("chunk 1" in note for note in there.value.__notes__)


@pytest.mark.slow
def test_process_workers_start_with_one_thread_per_library():
    before = {name: os.environ.get(name) for name in executors.THREAD_LIMITS}
    with get_executor("processes", workers=1) as ex:
        report = ex.map(_probe, None, [_ProbeTask()])[0]
    assert report.threads == "1" and report.pid != os.getpid()
    assert {name: os.environ.get(name) for name in executors.THREAD_LIMITS} == before


@pytest.mark.slow
def test_an_executor_passed_in_is_left_open(processes):
    with get_executor(processes) as borrowed:
        assert borrowed.workers == 2
        assert borrowed.map(_probe, None, [_ProbeTask(1)])[0].value == 1
    assert processes.map(_probe, None, [_ProbeTask(2)])[0].value == 2  # not closed


# ------------------------------------------------------------------------------ faults
def _children() -> set[int]:
    """This process's children, but multiprocessing's resource tracker (it lives as long as we
    do, whoever started it)."""
    pids = {p.pid for p in multiprocessing.active_children()}
    try:
        import psutil
    except ImportError:
        pass
    else:
        pids |= {p.pid for p in psutil.Process().children(recursive=True)}
    return pids - {multiprocessing.resource_tracker._resource_tracker._pid}


@pytest.mark.slow
def test_a_dead_worker_is_an_error_naming_the_chunks_then_a_new_pool():
    before = _children()
    with get_executor("processes", workers=2) as ex:
        assert ex.map(_probe, None, [_ProbeTask(0)])[0].value == 0
        tasks = [_ProbeTask(0, sleep=0.3), _ProbeTask(die=True), _ProbeTask(2, sleep=0.3)]
        with pytest.raises(ExecutorError, match="worker process died") as err:
            ex.map(_probe, None, tasks)
        assert 1 in err.value.chunks and set(err.value.chunks) <= {0, 1, 2}
        assert "(exit code 70;" in str(err.value)
        assert _children() <= before  # the broken pool is gone
        assert [r.value for r in ex.map(_probe, None, [_ProbeTask(3), _ProbeTask(4)])] == [3, 4]
    assert _children() <= before


def _stopped_by_a_signal(ex: ProcessExecutor) -> bool:
    """Whether every worker of ``ex`` was stopped by a signal (terminated or killed) rather than
    left to finish its chunk and exit (exit code 0)."""
    codes = [p.exitcode for p in ex._processes.values()]
    return bool(codes) and all(c is not None and c < 0 for c in codes)


@pytest.mark.slow
def test_leaving_with_an_error_stops_the_workers():
    before = _children()
    with pytest.raises(ValueError), get_executor("processes", workers=2) as ex:
        ex.map(_probe, None, [_ProbeTask(sleep=30.0), _ProbeTask(error="stop", sleep=0.2)])
    assert _stopped_by_a_signal(ex)  # the sleeping chunk was not waited for
    assert _children() <= before


@contextmanager
def _interrupt_after(seconds: float):
    """A real SIGINT to this (the main) thread after ``seconds``, as a terminal's Ctrl-C; the
    handler is Python's default for the test's duration (a test run started in the background
    inherits SIGINT ignored)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(
        seconds, signal.pthread_kill, (threading.main_thread().ident, signal.SIGINT)
    )
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)


@pytest.mark.slow
def test_ctrl_c_stops_and_joins_the_workers(monkeypatch):
    """A real SIGINT to this (the main) thread while map waits for chunks that sleep 30 s; some
    are still pending (2 run, 1 waits in the pool's queue): the pool's thread must not fail on
    them as their workers die (it raised InvalidStateError on the futures map had cancelled)."""
    failed: list = []
    monkeypatch.setattr(threading, "excepthook", failed.append)
    before = _children()
    ex = ProcessExecutor(workers=2)
    with pytest.raises(KeyboardInterrupt), _interrupt_after(1.0), ex:
        ex.map(_probe, None, [_ProbeTask(i, sleep=30.0) for i in range(6)])
    assert not failed, [f.exc_value for f in failed]
    assert _stopped_by_a_signal(ex)  # not waited for
    assert ex._pool is None and not any(p.is_alive() for p in ex._processes.values())
    assert len(ex._processes) >= 1  # there were workers to stop
    assert _children() <= before


def test_a_folder_left_by_a_dead_process_is_removed_by_the_next(tmp_path, monkeypatch):
    """A killed run's folder (all its processes killed at once: nothing could remove it)."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    done = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        text=True,
        capture_output=True,
        check=True,
    )
    host = socket.gethostname()
    dead = tmp_path / f"pdpso-shared-{done.stdout.strip()}@{host}-abc"
    alive = tmp_path / f"pdpso-shared-{os.getpid()}@{host}-def"
    elsewhere = tmp_path / f"pdpso-shared-{done.stdout.strip()}@not-{host}-ghi"
    for folder in (dead, alive, elsewhere):
        folder.mkdir()
    ex = ProcessExecutor(workers=1)
    _, path = ex._publish(None)  # makes this executor's folder, as a map does first
    assert path.parent.name.startswith(f"pdpso-shared-{os.getpid()}@{host}-")
    assert not dead.exists() and alive.is_dir() and elsewhere.is_dir()
    ex.close()
    assert not path.parent.exists()


ORPHAN = """
import os, sys, time
from pdpso.tuning.executors.processes import _init_worker
parent, folder = os.getpid(), sys.argv[1]
ready, tell = os.pipe()
child = os.fork()
if child:  # the parent: dies once its child watches it
    os.read(ready, 1)
    print(child, flush=True)
    os._exit(0)
_init_worker(parent, folder)  # not a pool's process: no parent-death signal, the watch only
os.write(tell, b"w")
time.sleep(60)
"""


@pytest.mark.slow
def test_an_orphaned_worker_removes_the_folder_and_exits(tmp_path):
    """The watch that ends a worker whose parent died (the parent-death signal's fallback)."""
    folder = tmp_path / "pdpso-shared-x"
    folder.mkdir()
    done = subprocess.run(
        [sys.executable, "-c", ORPHAN, str(folder)],
        text=True,
        capture_output=True,
        check=True,
        timeout=60,
    )
    child = int(done.stdout)
    deadline = time.monotonic() + 10
    while folder.exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not folder.exists(), done.stderr
    while Path(f"/proc/{child}").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not Path(f"/proc/{child}").exists() or "Z" in Path(f"/proc/{child}/stat").read_text()


# ------------------------------------------------------------------------------ Dask
@pytest.mark.slow
def test_a_worker_killed_mid_run_is_rescheduled_or_an_error():
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0"
        ) as cluster,
        get_executor(cluster.scheduler_address, workers=2, timeout=30) as ex,
    ):
        pids = list(ex.client.run(os.getpid).values())
        assert len(pids) == 2 and ex.workers == 2
        killer = threading.Timer(0.5, os.kill, (pids[0], signal.SIGKILL))
        killer.start()
        try:
            reports = ex.map(_probe, None, [_ProbeTask(i, sleep=1.0) for i in range(4)])
        except ExecutorError:
            pass  # given up: an error, never a wrong answer
        else:
            assert [r.value for r in reports] == [0, 1, 2, 3]
            assert pids[0] not in {r.pid for r in reports}
        finally:
            killer.cancel()
        # a chunk that kills every worker it runs on is given up, with an error
        with pytest.raises(ExecutorError, match=r"chunk \d") as err:
            ex.map(_probe, None, [_ProbeTask(0), _ProbeTask(die=True)])
        assert 1 in err.value.chunks
        client = ex.client
    assert client.status == "closed"  # the executor made this client, so it closed it


@pytest.mark.slow
def test_ctrl_c_cancels_the_dask_futures(dask, client):
    # 40 s of work on 2 workers: the scheduler's queue can only empty within the (generous)
    # deadline below if the interrupted map cancelled it
    with pytest.raises(KeyboardInterrupt), _interrupt_after(0.5):
        dask.map(_probe, None, [_ProbeTask(i, sleep=2.0) for i in range(40)])
    deadline = time.perf_counter() + 10
    while any(client.processing().values()) and time.perf_counter() < deadline:
        time.sleep(0.05)
    assert not any(client.processing().values())  # the scheduler runs none of them any more
    assert dask.map(_probe, None, [_ProbeTask(7)])[0].value == 7


@pytest.mark.slow
def test_a_client_passed_in_is_left_open(client):
    with get_executor(client) as ex:
        assert ex.map(_probe, None, [_ProbeTask(1)])[0].value == 1
    assert client.status == "running"


@pytest.mark.slow
def test_an_unreachable_scheduler_fails_within_the_timeout():
    pytest.importorskip("distributed")
    with socket.socket() as s:  # a port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ExecutorError, match=r"no Dask scheduler answered .* within 2 s"):
        get_executor(f"tcp://127.0.0.1:{port}", timeout=2)


class _QuietHandler(http.server.BaseHTTPRequestHandler):
    def log_message(self, *args) -> None:
        pass


@contextmanager
def _http_server():
    """The address of a web server on this machine (a port where a scheduler is not)."""
    with http.server.ThreadingHTTPServer(("127.0.0.1", 0), _QuietHandler) as server:
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        try:
            yield f"tcp://127.0.0.1:{server.server_address[1]}"
        finally:
            server.shutdown()


@contextmanager
def _silent_socket():
    """The address of a socket that accepts connections and never answers."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()  # the kernel accepts; nothing reads or writes
        yield f"tcp://127.0.0.1:{s.getsockname()[1]}"


@pytest.mark.parametrize("listener", [_http_server, _silent_socket], ids=["http", "silent"])
def test_something_else_on_the_port_fails_within_the_timeout(listener):
    """Dask's own timeout does not cover its handshake: without pdpso's deadline these wait for
    ever."""
    pytest.importorskip("distributed")
    outcome: list[BaseException] = []

    def connect() -> None:
        try:
            get_executor(address, timeout=1)
        except BaseException as e:
            outcome.append(e)

    with listener() as address:
        thread = threading.Thread(target=connect, daemon=True)
        thread.start()
        thread.join(60)  # a guard for the test run, far beyond the deadline
        assert not thread.is_alive(), f"get_executor({address!r}) did not return"
    [error] = outcome
    assert isinstance(error, ExecutorError)
    text = str(error)
    assert f"no Dask scheduler answered at {address} within 1 s" in text
    assert "\n" not in text


def test_without_dask_the_error_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'pdpso\[dask\]'") as err:
        get_executor("tcp://127.0.0.1:8786")
    assert isinstance(err.value, ImportError) and isinstance(err.value, pdpso.PdpsoError)
    assert get_executor("local").workers == 1  # the others do not need it


# ------------------------------------------------------------------------------ validation
@pytest.mark.parametrize("spec", ["process", "threads", "127.0.0.1:8786", "", 3, None])
def test_an_unknown_executor_is_refused_naming_the_choices(spec):
    with pytest.raises(pdpso.ConfigError, match=r"^executor: expected 'local', 'processes'"):
        get_executor(spec)


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_workers_must_be_a_count(workers):
    with pytest.raises(pdpso.ConfigError, match=r"^workers: expected an integer >= 1"):
        get_executor("processes", workers=workers)


@pytest.mark.parametrize("timeout", [0, -1.0, float("inf"), "10"])
def test_timeout_must_be_positive(timeout):
    with pytest.raises(pdpso.ConfigError, match=r"^timeout:"):
        get_executor("local", timeout=timeout)


def test_errors_pickle_with_their_fields():
    for error in (
        ExecutorError("dask", "lost", (1, 2)),
        MissingDependencyError("dask.distributed", "dask", "the Dask executor"),
    ):
        back = pickle.loads(pickle.dumps(error))
        assert type(back) is type(error) and str(back) == str(error)
    assert pickle.loads(pickle.dumps(ExecutorError("dask", "lost", (1, 2)))).chunks == (1, 2)
