"""A meshcat server in a child process that pdpso owns: started, reused, always stopped."""

from __future__ import annotations

import socket
import subprocess
import sys
import tempfile
import time
import weakref
from typing import IO, Any

from pdpso.exceptions import PdpsoError

try:
    import meshcat
    import umsgpack
    import zmq
    from meshcat.visualizer import ViewerWindow
except ImportError as e:  # pragma: no cover - meshcat is a dependency; this names the fix
    raise PdpsoError(f"pdpso.viz needs meshcat: run `pip install meshcat` ({e})") from e


# ---------------------------------------------------------------------------------- live server
_SERVER = r"""
import functools, os, sys
import tornado.ioloop, tornado.web
# Serve this machine only (meshcat's bridge would listen on every interface).
tornado.web.Application.listen = functools.partialmethod(
    tornado.web.Application.listen, address="127.0.0.1")
from meshcat.servers.zmqserver import ZMQWebSocketBridge
parent = os.getppid()
bridge = ZMQWebSocketBridge(zmq_url=sys.argv[1], port=int(sys.argv[2]))
print("web_url=" + bridge.web_url, flush=True)
def watch_parent():  # exit with the program that started us, even if it was killed
    if os.getppid() != parent:
        bridge.ioloop.stop()
tornado.ioloop.PeriodicCallback(watch_parent, 500).start()
bridge.run()
"""


class _Window(ViewerWindow):
    """meshcat's client window, with receive timeouts and without its banner."""

    def __init__(self, zmq_url: str, web_url: str | None, timeout: float) -> None:
        self.server_proc = None
        self.zmq_url = zmq_url
        self.timeout = timeout
        self.connect_zmq()
        self.web_url = web_url if web_url is not None else self._ask(b"url").decode("utf-8")

    def connect_zmq(self) -> None:
        super().connect_zmq()
        self.zmq_socket.setsockopt(zmq.RCVTIMEO, int(self.timeout * 1000))
        self.zmq_socket.setsockopt(zmq.LINGER, 0)

    def _ask(self, *frames: bytes) -> bytes:
        try:
            self.zmq_socket.send_multipart(list(frames))
            return self.zmq_socket.recv()
        except zmq.ZMQError as e:
            self.close()
            raise PdpsoError(f"the meshcat server at {self.zmq_url} did not answer ({e})") from e

    def send(self, command: Any) -> None:
        data = command.lower()
        self._ask(data["type"].encode(), data["path"].encode(), umsgpack.packb(data))

    def close(self) -> None:
        self.zmq_socket.close(linger=0)


class MeshcatServer:
    """A meshcat server (zmq → websocket bridge and web page) in a child process pdpso owns.

    Use it as a context manager or call :meth:`close`. It is also stopped when it is garbage
    collected or the interpreter exits, and the child exits by itself if its parent dies.
    It serves 127.0.0.1 only. :meth:`attach` connects to a server started elsewhere
    (``meshcat-server``), which :meth:`close` then leaves running.

    Args:
        zmq_ports: ports to try for the zmq socket.
        web_ports: ports to try for the web page.
        timeout: how long to wait for the server to start or answer [s].

    Raises:
        PdpsoError: no free port in a range, or the server did not start.
    """

    def __init__(
        self,
        *,
        zmq_ports: range = range(6000, 6100),
        web_ports: range = range(7000, 7100),
        timeout: float = 30.0,
    ) -> None:
        self._proc: subprocess.Popen | None = None
        self._finalizer: weakref.finalize | None = None
        failure = ""
        for _ in range(3):  # a port found free can be taken before the child binds it
            zmq_port = _free_port(zmq_ports, "zmq_ports")
            web_port = _free_port(web_ports, "web_ports", exclude=zmq_port)
            zmq_url = f"tcp://127.0.0.1:{zmq_port}"
            # Appending: the child's writes go to the end whatever the offset our reads leave.
            log = tempfile.TemporaryFile(mode="a+b")
            proc = subprocess.Popen(
                [sys.executable, "-u", "-c", _SERVER, zmq_url, str(web_port)],
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=log,
                start_new_session=True,
            )
            finalizer = weakref.finalize(self, _stop, proc, log)
            web_url, failure = _await_url(proc, log, timeout)
            if web_url is not None:
                self._proc, self._finalizer = proc, finalizer
                self._window = _Window(zmq_url, web_url, timeout)
                return
            finalizer()
        raise PdpsoError(f"the meshcat server did not start: {failure}")

    @classmethod
    def attach(cls, zmq_url: str, *, timeout: float = 10.0) -> MeshcatServer:
        """Connect to a running meshcat server, e.g. ``tcp://127.0.0.1:6000``."""
        self = cls.__new__(cls)
        self._proc, self._finalizer = None, None
        self._window = _Window(zmq_url, None, timeout)
        return self

    @property
    def url(self) -> str:
        """The viewer's web address."""
        return self._window.web_url

    @property
    def zmq_url(self) -> str:
        """The zmq address commands go to."""
        return self._window.zmq_url

    @property
    def pid(self) -> int | None:
        """Process id of the server child, or None for an attached server."""
        return None if self._proc is None else self._proc.pid

    @property
    def alive(self) -> bool:
        """Whether the child process runs (an attached server: whether it is connected)."""
        if self._proc is None:
            return not self._window.zmq_socket.closed
        return self._proc.poll() is None

    def visualizer(self) -> meshcat.Visualizer:
        """A ``meshcat.Visualizer`` that sends to this server."""
        return meshcat.Visualizer(window=self._window)

    def close(self) -> None:
        """Disconnect and stop the child process (kill it if it does not exit within 3 s)."""
        self._window.close()
        if self._finalizer is not None:
            self._finalizer()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _repr_html_(self) -> str:
        """The live viewer in a notebook cell (the browser must reach :attr:`url`)."""
        return (
            f'<iframe src="{self.url}" style="width: 100%; height: 480px; border: none"></iframe>'
        )

    def __repr__(self) -> str:
        state = "running" if self.alive else "closed"
        return f"MeshcatServer({self.url!r}, pid={self.pid}, {state})"


def _free_port(ports: range, name: str, exclude: int | None = None) -> int:
    for port in ports:
        if port == exclude:
            continue
        with socket.socket() as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as tornado and zmq do
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise PdpsoError(
        f"{name}: every port in {ports.start}–{ports.stop - 1} is in use; "
        "close other meshcat servers or pass another range"
    )


def _await_url(proc: subprocess.Popen, log: IO[bytes], timeout: float) -> tuple[str | None, str]:
    """The server's web URL once it prints it, or (None, why it failed)."""
    deadline = time.monotonic() + timeout
    while True:
        log.seek(0)
        text = log.read(1 << 16).decode("utf-8", "replace")
        for line in text.splitlines():
            if line.startswith("web_url="):
                return line[len("web_url=") :].strip(), ""
        if proc.poll() is not None:
            tail = text.strip().splitlines()[-3:]
            return None, f"exit code {proc.returncode}: " + " | ".join(tail)
        if time.monotonic() > deadline:
            return None, f"no answer within {timeout} s"
        time.sleep(0.05)


def _stop(proc: subprocess.Popen, log: IO[bytes]) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    log.close()
