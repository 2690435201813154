"""Headless Chromium for the browser tests: finding it, screenshots, colour counts."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

BROWSER_TIMEOUT = 90  # [s] per Chromium launch
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    # WebGL on the CPU; explicit, as Chromium deprecates falling back to it silently.
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--window-size=800,600",
]


def find_chromium() -> str:
    """The Chromium executable; skips the test when there is none (or no Pillow)."""
    pytest.importorskip("PIL", reason="the browser tests read screenshots with Pillow")
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if found := shutil.which(name):
            return found
    if Path("/usr/bin/chromium").is_file():
        return "/usr/bin/chromium"
    pytest.skip("no Chromium found (apt-get install chromium): browser tests need it")


def screenshots(chromium: str, pages: dict[str, tuple[Path, int]], tmp: Path) -> dict:
    """Render pages {name: (html, virtual time budget [ms])} in parallel; name -> RGB (H, W, 3)."""
    from PIL import Image

    procs = {}
    for name, (html, budget) in pages.items():
        png = tmp / f"{name}.png"
        profile = tmp / f"profile-{name}"
        args = [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--virtual-time-budget={budget}",
            f"--screenshot={png}",
            html.as_uri(),
        ]
        procs[name] = (
            png,
            subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT),
        )
    shots = {}
    for name, (png, proc) in procs.items():
        try:
            log, _ = proc.communicate(timeout=BROWSER_TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            pytest.fail(f"Chromium took more than {BROWSER_TIMEOUT} s on {name}")
        assert png.is_file(), f"no screenshot of {name}: {log.decode(errors='replace')[-2000:]}"
        shots[name] = np.asarray(Image.open(png).convert("RGB")).astype(int)
    return shots


def orange(img: np.ndarray) -> int:  # the paper arm's point masses, rgba (0.85, 0.35, 0.15)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r > 150) & (r - g > 70) & (g - b > 20)).sum())
