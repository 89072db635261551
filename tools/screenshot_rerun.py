"""
Take a picture of Rerun's views of a recording, for the README.

    python tools/screenshot_rerun.py RUN.rrd docs/rerun_views.png

It serves the recording with Rerun's web viewer on the loopback interface, opens it in a
headless Chromium driven by playwright, waits for the viewer to load and draw, and saves
a PNG. Needs, besides the `viz` extra: `pip install playwright` and Debian's `chromium`
(`apt-get install chromium`); playwright's own browser download is not used. Not part
of the tests: a developer's tool.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time
from typing import Sequence

CHROMIUM = '/usr/bin/chromium'
# Software rendering: there is no GPU where this runs.
CHROMIUM_ARGS = ['--no-sandbox', '--disable-gpu', '--enable-unsafe-swiftshader',
                 '--use-angle=swiftshader', '--disable-background-networking',
                 '--disable-component-update', '--disable-sync']
_ANSI = re.compile(r'\x1b\[[0-9;]*m')
_URL = re.compile(r'connect at (http://127\.0\.0\.1:\d+\?\S+)')


def rerun_binary() -> str:
    """Return the Rerun viewer binary (not the Python wrapper, which outlives a kill)."""
    import rerun_cli

    return os.path.join(os.path.dirname(rerun_cli.__file__), 'rerun')


def screenshot(recording: Path, out: Path, *, wait: float, width: int, height: int) -> None:
    """Serve ``recording`` on loopback, open it in Chromium, save a PNG to ``out``."""
    from playwright.sync_api import sync_playwright

    env = dict(os.environ, CI='1')  # the viewer's analytics stay off
    with tempfile.TemporaryFile('w+') as log:
        # Output to a file, not a pipe that nobody reads and that could fill up.
        viewer = subprocess.Popen(
            [rerun_binary(), str(recording), '--web-viewer', '--bind', '127.0.0.1',
             '--renderer', 'webgl', '--web-viewer-port', '0', '--port', '0'],
            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        try:
            url = None
            deadline = time.monotonic() + 30.0
            while url is None and time.monotonic() < deadline and viewer.poll() is None:
                time.sleep(0.2)
                log.seek(0)
                match = _URL.search(_ANSI.sub('', log.read()))
                url = match.group(1) if match else None
            if url is None:
                raise SystemExit('the Rerun web viewer did not say where it is')
            with sync_playwright() as playwright:
                browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True,
                                                     args=CHROMIUM_ARGS)
                page = browser.new_page(viewport={'width': width, 'height': height})
                page.goto(url, wait_until='load', timeout=60_000)
                page.wait_for_timeout(wait * 1000.0)
                # Generous: a software-rendered frame on a loaded machine is slow.
                page.screenshot(path=str(out), timeout=180_000)
                browser.close()
        finally:
            os.killpg(viewer.pid, signal.SIGTERM)
            try:
                viewer.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(viewer.pid, signal.SIGKILL)


def main(argv: Sequence[str] | None = None) -> int:
    """Parse the command line and take the picture."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('recording', type=Path, help='an .rrd (or .mcap) file')
    parser.add_argument('out', type=Path, help='the PNG to write')
    parser.add_argument('--wait', type=float, default=25.0,
                        help='seconds to let the viewer load and draw (default: 25)')
    parser.add_argument('--size', default='1600x900', help='viewport WIDTHxHEIGHT')
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.lower().split('x'))
    screenshot(args.recording, args.out, wait=args.wait, width=width, height=height)
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
