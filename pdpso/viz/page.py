"""The self-contained animation page, and the same page inside a notebook cell.

:class:`_RecordingWindow` stands in for meshcat's server: it keeps the scene's commands in order
and writes them, with meshcat's viewer script, into one HTML page (what :func:`export_html`
writes). In a notebook the page is shown by :class:`InlinePage`: an ``<iframe>`` whose
``srcdoc`` holds the whole page, so it needs no server and no file, works on a remote kernel,
and is saved with the notebook.
"""

from __future__ import annotations

import base64
import gzip
import html
import sys
from pathlib import Path
from typing import Any

from pdpso.checks import strict_keywords
from pdpso.exceptions import ConfigError, PdpsoError

try:
    import meshcat
    import umsgpack
except ImportError as e:  # pragma: no cover - meshcat is a dependency; this names the fix
    raise PdpsoError(f"pdpso.viz needs meshcat: run `pip install meshcat` ({e})") from e

_ZIP_ABOVE = 32_000  # commands above this many bytes are gzip-compressed in the HTML
_VIEWER_JS = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"


class _RecordingWindow:
    """A meshcat window that keeps commands instead of sending them to a server.

    Like meshcat's server it keeps only the latest object, transform and property value per
    path, but it keeps them in the order they were first sent.
    """

    def __init__(self) -> None:
        self._commands: dict[tuple[str, ...], bytes] = {}

    def send(self, command: Any) -> None:
        data = command.lower()
        kind, path = data["type"], data["path"]
        if kind == "delete":
            inside = [k for k in self._commands if k[1] == path or k[1].startswith(path + "/")]
            for key in inside:
                del self._commands[key]
            return
        if kind == "set_object":
            for key in [k for k in self._commands if k[0] == "set_property" and k[1] == path]:
                del self._commands[key]
        key = (kind, path, data["property"]) if kind == "set_property" else (kind, path)
        self._commands[key] = umsgpack.packb(data)

    def get_scene(self) -> str:
        """The self-contained HTML page (what ``meshcat.Visualizer.static_html()`` returns)."""
        entries = []
        for data in self._commands.values():
            zipped = len(data) > _ZIP_ABOVE
            blob = gzip.compress(data, compresslevel=6, mtime=0) if zipped else data
            entries.append(f'[{int(zipped)},"{base64.b64encode(blob).decode("ascii")}"]')
        return _PAGE.format(
            viewer=_VIEWER_JS.read_text(encoding="utf-8"), commands=",\n".join(entries)
        )


_PAGE = """<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>pdpso animation</title>
<style>body {{margin: 0;}} #meshcat-pane {{width: 100vw; height: 100vh; overflow: hidden;}}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>{viewer}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var commands = [
{commands}
];
async function inflate(bytes) {{
  var stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("gzip"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}}
(async function () {{
  for (var [zipped, text] of commands) {{
    var bytes = Uint8Array.from(atob(text), function (c) {{ return c.charCodeAt(0); }});
    try {{
      viewer.handle_command_bytearray(zipped ? await inflate(bytes) : bytes);
    }} catch (error) {{  // one object the viewer cannot draw must not stop the rest
      console.error("pdpso: a scene command failed:", error);
    }}
  }}
  document.body.dataset.pdpsoReady = "1";  // for tools that wait for the scene to load
}})();
</script>
</body>
</html>
"""


class InlinePage:
    """An animation page shown in a notebook cell (Jupyter calls :meth:`_repr_html_`).

    Args:
        page: the page's HTML text (what :func:`~pdpso.viz.export_html` writes).
        height: the cell's height [CSS px]; the width is the cell's.
    """

    def __init__(self, page: str, height: int = 480) -> None:
        self.page, self.height = page, height

    def _repr_html_(self) -> str:
        return (
            f'<iframe srcdoc="{html.escape(self.page, quote=True)}" '
            f'style="width: 100%; height: {self.height}px; border: none"></iframe>'
        )

    def __repr__(self) -> str:
        return f"InlinePage({len(self.page)} characters, height={self.height})"


@strict_keywords
def embed(path: str | Path, *, height: int = 480) -> InlinePage:
    """A page written by :func:`~pdpso.viz.export_html`, to show in a notebook cell.

    Args:
        path: the HTML file.
        height: the cell's height [CSS px], > 0.

    Returns:
        The page; as a cell's last expression (or through ``IPython.display.display``) it shows
        the animation inline.

    Raises:
        ConfigError: ``path`` is not a readable file, or ``height`` is not a positive integer.
    """
    if isinstance(height, bool) or not isinstance(height, int) or height <= 0:
        raise ConfigError("height", "a positive number of pixels (int)", height)
    try:
        return InlinePage(Path(path).read_text(encoding="utf-8"), height)
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError("path", "a readable HTML file written by export_html", str(path)) from e


def in_notebook() -> bool:
    """Whether this runs in a Jupyter kernel (an IPython shell with a kernel attached)."""
    ipython = sys.modules.get("IPython")
    shell = ipython.get_ipython() if ipython is not None else None
    return shell is not None and getattr(shell, "kernel", None) is not None
