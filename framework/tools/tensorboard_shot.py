"""A run's TensorBoard, served on localhost and photographed by headless Chromium.

``python -m framework.tools.tensorboard_shot RUN_DIR --out PNG [--tags REGEX]`` starts
``tensorboard --logdir RUN_DIR/tensorboard`` on a free localhost port, waits until it answers,
has Chromium (headless, software WebGL) render its scalars dashboard filtered to ``--tags``,
saves the screenshot and stops the server. For docs and for machines without a display; the
suite runs it on a fresh run (tests/framework/test_monitor.py).
"""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path
from urllib.parse import quote

from framework.tools.cli import CommandParser, UsageError, run_command

PROG = "tensorboard_shot"
BROWSERS = ("chromium", "chromium-browser", "google-chrome")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(url: str, seconds: float) -> None:
    """Poll ``url`` until it answers 200 (RuntimeError after ``seconds``)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            with urllib.request.urlopen(url, timeout=2) as reply:
                if reply.status == 200:
                    return
        except (urllib.error.URLError, ConnectionError, TimeoutError):
            pass
        time.sleep(0.3)
    raise RuntimeError(f"{url} did not answer within {seconds:g} s")


def screenshot(logdir: Path, png: Path, tags: str = "", size=(1400, 900), budget_ms=20000):
    """Serve ``logdir`` with TensorBoard and save Chromium's screenshot of it to ``png``."""
    browser = next((b for b in map(shutil.which, BROWSERS) if b), None)
    if browser is None:
        raise UsageError(f"no headless browser found; allowed: one of {', '.join(BROWSERS)}")
    tensorboard = Path(sys.executable).with_name("tensorboard")
    port = free_port()
    server = subprocess.Popen(
        [str(tensorboard), "--logdir", str(logdir), "--host", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        base = f"http://127.0.0.1:{port}/"
        wait_for(base, 60)
        url = f"{base}?darkMode=false#scalars&tagFilter={quote(tags)}"
        with tempfile.TemporaryDirectory() as profile:
            cmd = [
                browser, "--headless", "--no-sandbox", "--disable-gpu",
                "--enable-unsafe-swiftshader", "--no-first-run", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", f"--user-data-dir={profile}",
                f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={budget_ms}",
                f"--screenshot={png}", url,
            ]  # fmt: skip
            subprocess.run(cmd, capture_output=True, text=True, timeout=180)
        if not png.exists():
            raise RuntimeError(f"{browser} wrote no screenshot of {url}")
    finally:
        server.terminate()
        server.wait(timeout=30)


def main(argv: list[str] | None = None) -> int:
    """Command line: RUN_DIR --out PNG [--tags REGEX]; returns the exit status."""

    def body() -> int:
        p = CommandParser(prog=PROG, description="Screenshot a run's TensorBoard.")
        p.add_argument("run_dir", type=Path, help="a run written with log.backend=tensorboard")
        p.add_argument("--out", type=Path, required=True, help="the PNG to write")
        p.add_argument("--tags", default="", help="regex of the tags to show (default: all)")
        a = p.parse_args(argv)
        logdir = a.run_dir / "tensorboard"
        if not logdir.is_dir():
            raise UsageError(f"{str(a.run_dir)!r} has no tensorboard/; allowed: a run with "
                             "log.backend=tensorboard")  # fmt: skip
        screenshot(logdir, a.out, a.tags)
        print(f"{PROG}: {logdir} → {a.out}")
        return 0

    return run_command(PROG, body)


if __name__ == "__main__":
    sys.exit(main())
