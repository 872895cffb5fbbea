"""docs/viewer_motorcycle.jpg: the Rerun web viewer, in headless Chromium, showing the
recording `stereo-disp --rerun` makes of scikit-image's Middlebury motorcycle (its published
calibration), the point cloud seen from the side.

    python -m bench.viewer_picture [--out docs/viewer_motorcycle.jpg] [--wait 45]

Needs the viewer extra (`rerun`), Debian's `chromium` and websocket-client (the script drives
Chromium over its DevTools protocol: the web viewer draws after the page has loaded, so a
plain `chromium --screenshot` catches an empty page).  The motorcycle is only evaluated on.
"""
from __future__ import annotations

import argparse
import base64
import json
import os
import socket
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

import cv2
import numpy as np

from bench.throughput import installed_command

ROOT = Path(__file__).resolve().parent.parent
# scikit-image's stereo_motorcycle docstring: its calibration at the quarter size it ships
MOTORCYCLE = ["--focal", "994.978", "--baseline", "0.193001", "--doffs", "31.086",
              "--cx", "311.193", "--cy", "254.877"]
WINDOW = (1400, 800)


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def record(work: Path) -> Path:
    """The motorcycle run with --rerun (every point of the cloud); the recording."""
    import skimage.data

    left, right, _ = skimage.data.stereo_motorcycle()
    for name, view in (("left", left), ("right", right)):
        cv2.imwrite(str(work / f"{name}.png"), view[..., ::-1])
    recording = work / "motorcycle.rrd"
    subprocess.run([installed_command(), str(work / "left.png"), str(work / "right.png"), "-o",
                    str(work / "d.png"), *MOTORCYCLE, "--rerun", str(recording),
                    "--rerun-stride", "1", "-q"], check=True)
    return recording


def side_blueprint(path: Path) -> Path:
    """The layout of the picture: the 3D scene seen from the right of the camera (y down is
    up), beside the left view and the disparity."""
    import rerun.blueprint as rrb

    side = rrb.EyeControls3D(position=(3.3, -1.0, 2.0), look_target=(0.0, -0.1, 3.2),
                             eye_up=(0.0, -1.0, 0.0))
    rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="world", name="world: the point cloud from the side",
                          contents=["+ /world/**", "- /world/camera/depth"],
                          eye_controls=side, line_grid=False),
        rrb.Vertical(rrb.Spatial2DView(origin="world/camera/left", name="world/camera/left"),
                     rrb.Spatial2DView(origin="images/disparity", name="images/disparity")),
        column_shares=[3, 1]), collapse_panels=True).save("stereo-disp", str(path))
    return path


def screenshot(url: str, wait_s: float, out_png: Path) -> None:
    """`url` in headless Chromium (software WebGL), `wait_s` seconds after it was opened."""
    import websocket

    port = free_port()
    chrome = subprocess.Popen(
        ["chromium", "--headless=new", "--no-sandbox", "--use-angle=swiftshader",
         "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
         f"--window-size={WINDOW[0]},{WINDOW[1]}", f"--remote-debugging-port={port}",
         "--remote-allow-origins=*", "about:blank"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(150):
            try:
                tabs = json.load(urllib.request.urlopen(f"http://127.0.0.1:{port}/json"))
                break
            except OSError:
                time.sleep(0.2)
        page = next(tab for tab in tabs if tab["type"] == "page")
        connection = websocket.create_connection(page["webSocketDebuggerUrl"], timeout=120)
        calls = iter(range(1, 100))

        def call(method, **params):
            number = next(calls)
            connection.send(json.dumps({"id": number, "method": method, "params": params}))
            while True:
                answer = json.loads(connection.recv())
                if answer.get("id") == number:
                    return answer
        call("Emulation.setDeviceMetricsOverride", width=WINDOW[0], height=WINDOW[1],
             deviceScaleFactor=1, mobile=False)
        call("Page.navigate", url=url)
        time.sleep(wait_s)
        shot = call("Page.captureScreenshot", format="png")
        out_png.write_bytes(base64.b64decode(shot["result"]["data"]))
    finally:
        chrome.kill()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "viewer_motorcycle.jpg")
    parser.add_argument("--wait", type=float, default=45.0,
                        help="seconds the page is given to load and draw")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        work = Path(work)
        recording, layout = record(work), side_blueprint(work / "side.rbl")
        config = work / "config"  # the viewer's analytics off, for this run only
        env = {**os.environ, "XDG_CONFIG_HOME": str(config)}
        subprocess.run(["rerun", "analytics", "disable"], env=env, check=True,
                       capture_output=True)
        web, grpc = free_port(), free_port()
        server = subprocess.Popen(["rerun", "--serve-web", "--web-viewer-port", str(web),
                                   "--port", str(grpc), str(recording), str(layout)], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            time.sleep(3)
            source = f"rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Frelay"
            screenshot(f"http://127.0.0.1:{web}/?url={source}", args.wait, work / "shot.png")
        finally:
            server.terminate()
            server.wait(timeout=30)
        image = cv2.imread(str(work / "shot.png"))
        if image is None or np.ptp(image) < 50:
            raise SystemExit("the viewer drew nothing: give it longer (--wait)")
        cv2.imwrite(str(args.out), image, [cv2.IMWRITE_JPEG_QUALITY, 85])
    print(f"{args.out}: {image.shape[1]}x{image.shape[0]}, {args.out.stat().st_size} bytes")


if __name__ == "__main__":
    main()
