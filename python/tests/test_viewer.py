"""`motionspace view`: the site plays in a real browser (Debian's chromium, headless, driven by
puppeteer-core): no console errors, the bodies are drawn, the pose changes between two times of
the slider, all panels share one canvas and camera, the bodies fill most of the view's height and
their labels sit under them. Served by `motionspace view --serve`."""
import json
import os
import shutil
import socket
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest

import motionspace as ms
from conftest import CLI

WEB = Path(__file__).resolve().parents[2] / "web"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_viewer_site_plays_in_chromium(tmp_path, run_dir, anchored_path):
    chromium = shutil.which("chromium")
    if chromium is None or shutil.which("node") is None or not (WEB / "node_modules" / "puppeteer-core").is_dir():
        pytest.skip("chromium, node or web/node_modules (npm ci in web/) missing: skipping the browser test")
    space = ms.MotionSpace.load(str(run_dir))
    space.sample(2, seed=3, out=str(tmp_path / "samples"))
    space.interpolate(ms.load_dataset(anchored_path), 0, 1, steps=3, out=str(tmp_path / "walk_to_run"))
    port = free_port()
    server = subprocess.Popen([CLI, "view", str(tmp_path / "samples"), str(tmp_path / "walk_to_run"), "--out", str(tmp_path / "site"),
                               "--serve", str(port)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        first = server.stdout.readline()
        assert "2 panels, 1 interpolation(s) of 3 steps" in first, first
        url = f"http://127.0.0.1:{port}/"
        assert url in server.stdout.readline()
        for _ in range(50):  # the server needs a moment to listen
            try:
                assert b"importmap" in urllib.request.urlopen(url, timeout=1).read()
                break
            except OSError:
                time.sleep(0.1)
        manifest = json.loads((tmp_path / "site" / "manifest.json").read_text())
        columns = manifest["columns"]
        assert [c["name"] for c in columns] == ["sample_000", "sample_001", "walk_to_run"]
        assert [s["k"] for s in columns[2]["steps"]] == [0.0, 0.5, 1.0]
        assert (tmp_path / "site" / "vendor" / "three" / "build" / "three.module.js").exists()  # offline: three.js travels with the site
        done = subprocess.run(["node", str(WEB / "tools" / "browser_check.mjs"), url, str(tmp_path / "viewer.png")],
                              capture_output=True, text=True, timeout=180, env={**os.environ, "CHROMIUM": chromium})
        report = json.loads(done.stdout.strip().splitlines()[-1])
        assert report["errors"] == [], report
        assert report["drawn_pixels"] > 500 and report["changed_pixels"] > 100, report
        assert report["canvases"] == 1 and len(report["panels"]) == 3, report
        # The camera frames the bodies to fill most of the view's height; labels sit under them.
        assert report["bodies"]["height_fraction"] > 0.6, report
        assert [label["text"] for label in report["labels"]] == ["sample_000", "sample_001", "walk_to_run"], report
        for label in report["labels"]:
            assert label["body_bottom"] is not None and label["body_bottom"] - 10 < label["top"] < label["body_bottom"] + 80, label
        # No ghost unless asked for; pressing play keeps what the toggle set.
        ghosts = report["ghosts"]
        assert ghosts["initial"] == 0 and ghosts["after_play"] == 0, report
        assert ghosts["toggled_then_play"] == len(report["panels"]) and ghosts["checkbox_after_play"] is True, report
        assert done.returncode == 0, done.stdout + done.stderr
        assert (tmp_path / "viewer.png").stat().st_size > 10_000
    finally:
        server.terminate()
        server.wait(timeout=10)


def test_interpolation_pairs_get_a_viewer(tmp_path, run_dir, anchored_path):
    """`eval interpolate` (and so `report`) writes a site per pair: start | PCA | SLERP | ours | target over k."""
    chromium = shutil.which("chromium")
    if chromium is None or shutil.which("node") is None or not (WEB / "node_modules" / "puppeteer-core").is_dir():
        pytest.skip("chromium, node or web/node_modules (npm ci in web/) missing: skipping the browser test")
    subprocess.run([CLI, "eval", "interpolate", "--model", str(run_dir), "--data", str(anchored_path), "--from", "0", "--to", "1",
                    "--steps", "5", "--out", str(tmp_path / "eval")], check=True, capture_output=True)
    pair = json.loads((tmp_path / "eval" / "metrics.json").read_text())["pairs"][0]
    site = Path(pair["viewer"]).parent
    columns = json.loads((site / "manifest.json").read_text())["columns"]
    assert [c["name"] for c in columns] == ["start", "PCA", "SLERP", "ours", "target"]
    assert all(len(c["steps"]) == 5 for c in columns[1:4])
    port = free_port()
    server = subprocess.Popen(["/usr/bin/python3", "-m", "http.server", str(port), "--bind", "127.0.0.1", "--directory", str(site)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        url = f"http://127.0.0.1:{port}/"
        for _ in range(50):
            try:
                urllib.request.urlopen(url, timeout=1)
                break
            except OSError:
                time.sleep(0.1)
        done = subprocess.run(["node", str(WEB / "tools" / "browser_check.mjs"), url, str(tmp_path / "pair.png")], capture_output=True, text=True,
                              timeout=180, env={**os.environ, "CHROMIUM": chromium, "K": "2"})
        report = json.loads(done.stdout.strip().splitlines()[-1])
        assert report["errors"] == [] and report["panels"] == ["start", "PCA", "SLERP", "ours", "target"], report
        assert done.returncode == 0, done.stdout + done.stderr
    finally:
        server.terminate()
        server.wait(timeout=10)
