"""A real browser (headless Debian Chromium via Playwright) renders the live Meshcat scene."""

import shutil
import tempfile
import time

import numpy as np
import pytest
from PIL import Image

from vf_drake.cli import ScenarioPath
from vf_drake.scenario import LoadScenario

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
# Flags for a root, offline, GPU-less machine (see ../shared/DESIGN.md).
ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


def _screenshot(page, path) -> np.ndarray:
    time.sleep(4.0)  # the meshes arrive over the websocket after the page loads
    page.screenshot(path=str(path))
    return np.asarray(Image.open(path).convert("RGB"), dtype=int)


@pytest.mark.skipif(not shutil.which("chromium"), reason="Debian chromium is not installed")
def test_chromium_shows_the_robot_in_meshcat(tmp_path):
    from playwright.sync_api import sync_playwright
    from pydrake.systems.analysis import Simulator

    from vf_drake.diagram import BuildSimulation
    from vf_drake.simulation import StartContext
    from vf_drake.visualization import StartMeshcat

    scenario = LoadScenario(ScenarioPath("virtual_rcm"))
    meshcat = StartMeshcat()
    assert meshcat.web_url().startswith("http://localhost:")
    sim = BuildSimulation(scenario, meshcat=meshcat)
    Simulator(sim.diagram, StartContext(sim, seed=0)).AdvanceTo(0.05)

    with sync_playwright() as playwright:
        browser = playwright.chromium.launch_persistent_context(
            tempfile.mkdtemp(),
            executable_path=CHROMIUM,
            args=ARGS,
            headless=True,
            viewport={"width": 800, "height": 600},
        )
        try:
            page = browser.new_page()
            page.goto(meshcat.web_url())
            with_robot = _screenshot(page, tmp_path / "robot.png")
            assert meshcat.GetNumActiveConnections() >= 1
            meshcat.SetProperty("/drake/visualizer", "visible", False)
            meshcat.SetProperty("/fixtures", "visible", False)
            empty = _screenshot(page, tmp_path / "empty.png")
        finally:
            browser.close()
    changed = np.any(np.abs(with_robot - empty) > 40, axis=2)
    # The robot covers a real part of the view (at least 1 % of the pixels).
    assert changed.mean() > 0.01, f"only {changed.mean():.4f} of the pixels show the robot"


def test_meshcat_listens_on_localhost_by_default():
    import socket
    import urllib.request

    from vf_drake.visualization import StartMeshcat

    meshcat = StartMeshcat()
    port = meshcat.port()
    assert meshcat.web_url() == f"http://localhost:{port}"
    with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=5) as page:
        assert b"meshcat" in page.read().lower()
    # Not on the machine's other interfaces.
    others = {
        info[4][0]
        for info in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)
        if not info[4][0].startswith("127.")
    }
    for address in others:
        with pytest.raises(OSError):
            socket.create_connection((address, port), timeout=2).close()


def test_a_port_meshcat_cannot_listen_on_is_a_clear_error():
    from vf_drake.errors import VfDrakeError
    from vf_drake.visualization import StartMeshcat

    meshcat = StartMeshcat()
    with pytest.raises(
        VfDrakeError, match=rf"Meshcat cannot listen on host 'localhost', port {meshcat.port()}: "
    ):
        StartMeshcat(port=meshcat.port())
