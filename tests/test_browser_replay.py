"""The replay, ``recording.html``, in a real browser.

A short ``uuv-drake run barrel_cleaning`` writes its replay; Debian's headless Chromium
(installed by scripts/bootstrap.sh) opens it, driven over the DevTools protocol on a
pipe (``--remote-debugging-pipe``: no websocket, no extra package, no browser download).
The test fails on any JavaScript error, reads Meshcat's scene tree and animation in the
page, checks that the default camera sees the vehicle, the arm, the tool and the barrel
(rays from the camera reach each of them first, not the hull in front), and saves a
screenshot. The replay's drawings (the planned paths, the tool's trace) are checked in
the browser on their own; the whole 150 s default run's replay (size, trace) is a slow
case; the drawing helpers of :mod:`uuv_drake.outputs` are tested without a browser.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from uuv_drake.outputs import (
    MESHCAT_FOV_DEG,
    PLANNED_PATH_LIFT_M,
    REPLAY_VIEW_FROM_W,
    TRACE_LIFT_M,
    TRACE_SPACING_M,
    default_view,
    draw_replay_overlays,
    set_replay_view,
    tool_trace_points,
    tube_mesh,
)
from uuv_drake.scenarios import load_scenario

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="no chromium on PATH (scripts/bootstrap.sh installs Debian's)")

WIDTH, HEIGHT = 1280, 800
GROUPS = {
    "vehicle": ["drake", "visualizer", "uuv"],
    "arm": ["drake", "visualizer", "puma560"],
    "tool": ["drake", "visualizer", "tool"],
    "barrel": ["drake", "visualizer", "barrel"],
    "planned": ["replay", "planned"],
    "trace": ["replay", "tool_trace"],
}
"""Meshcat paths of what the replay must hold (MeshcatVisualizer's and the replay's)."""


class DevTools:
    """Headless Chromium driven over the DevTools protocol on a pipe: messages are JSON
    ending in a NUL byte, Chromium reads them on its fd 3 and answers on its fd 4."""

    def __init__(self, width: int = WIDTH, height: int = HEIGHT):
        self._profile = tempfile.mkdtemp(prefix="uuv_drake_chromium_")
        to_chrome_r, self._to_chrome = os.pipe()
        self._from_chrome, from_chrome_w = os.pipe()
        # The ends Chromium keeps, above fd 10, so bash's moves onto 3 and 4
        # below cannot close one of them.
        read_end = fcntl.fcntl(to_chrome_r, fcntl.F_DUPFD, 10)
        write_end = fcntl.fcntl(from_chrome_w, fcntl.F_DUPFD, 10)
        for fd in (to_chrome_r, from_chrome_w):
            os.close(fd)
        self._process = subprocess.Popen(
            ["/bin/bash", "-c", f'exec "$@" 3<&{read_end} 4>&{write_end} {read_end}<&- {write_end}>&-',
             "bash", CHROMIUM, "--headless=new", "--no-sandbox", "--remote-debugging-pipe",
             f"--user-data-dir={self._profile}", "--no-first-run", "--mute-audio",
             "--disable-dev-shm-usage",
             "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
             f"--window-size={width},{height}", "about:blank"],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            pass_fds=(read_end, write_end))
        os.close(read_end)
        os.close(write_end)
        self._buffer = b""
        self._id = 0
        self.events: list[dict] = []

    def _read(self, timeout_s: float) -> dict:
        while b"\0" not in self._buffer:
            ready, _, _ = select.select([self._from_chrome], [], [], max(timeout_s, 0.0))
            if not ready:
                raise TimeoutError("chromium did not answer in time")
            chunk = os.read(self._from_chrome, 1 << 20)
            if not chunk:
                raise RuntimeError(f"chromium exited (code {self._process.poll()})")
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def send(self, method: str, params: dict | None = None, session: str | None = None,
             timeout_s: float = 60.0) -> dict:
        """Send one command and return its result; events read meanwhile are kept."""
        self._id += 1
        message = {"id": self._id, "method": method, "params": params or {}}
        if session:
            message["sessionId"] = session
        os.write(self._to_chrome, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout_s
        while True:
            reply = self._read(deadline - time.monotonic())
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply["result"]
            self.events.append(reply)

    def wait_event(self, method: str, session: str | None = None,
                   timeout_s: float = 60.0) -> dict:
        deadline = time.monotonic() + timeout_s
        seen = 0
        while True:
            for event in self.events[seen:]:
                if event.get("method") == method and event.get("sessionId") == session:
                    return event
            seen = len(self.events)
            self.events.append(self._read(deadline - time.monotonic()))

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout_s=10.0)
        except (OSError, RuntimeError, TimeoutError):
            pass
        try:
            self._process.wait(10)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait()
        os.close(self._to_chrome)
        os.close(self._from_chrome)
        shutil.rmtree(self._profile, ignore_errors=True)


class Page:
    """A new tab of a DevTools browser, opened on a file; its JavaScript errors kept."""

    def __init__(self, browser: DevTools, html: Path):
        self.browser = browser
        self.target = browser.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = browser.send("Target.attachToTarget",
                                    {"targetId": self.target, "flatten": True})["sessionId"]
        for domain in ("Runtime", "Page", "Log"):
            self.send(f"{domain}.enable")
        self.send("Emulation.setDeviceMetricsOverride",
                  {"width": WIDTH, "height": HEIGHT, "deviceScaleFactor": 1, "mobile": False})
        self.send("Page.navigate", {"url": Path(html).absolute().as_uri()})
        browser.wait_event("Page.loadEventFired", self.session, timeout_s=120.0)

    def close(self) -> None:
        self.browser.send("Target.closeTarget", {"targetId": self.target})

    def send(self, method: str, params: dict | None = None, timeout_s: float = 60.0) -> dict:
        return self.browser.send(method, params, self.session, timeout_s)

    def evaluate(self, expression: str, timeout_s: float = 60.0):
        """The value of a JavaScript expression (a promise is awaited); an exception fails."""
        result = self.send("Runtime.evaluate", {"expression": expression, "awaitPromise": True,
                                                "returnByValue": True}, timeout_s)
        if "exceptionDetails" in result:
            details = result["exceptionDetails"]
            raise AssertionError("JavaScript: " + details.get("exception", {}).get(
                "description", details.get("text", "")))
        return result["result"].get("value")

    def screenshot(self, path: Path) -> Path:
        self.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")
        shot = self.send("Page.captureScreenshot", {"format": "png"})
        path.write_bytes(base64.b64decode(shot["data"]))
        return path

    def errors(self) -> list[str]:
        """Uncaught exceptions, console.error/assert calls and error log entries so far."""
        found = []
        for event in self.browser.events:
            if event.get("sessionId") != self.session:
                continue
            params = event.get("params", {})
            method = event.get("method")
            if method == "Runtime.exceptionThrown":
                details = params["exceptionDetails"]
                found.append(details.get("exception", {}).get("description", details["text"]))
            elif method == "Runtime.consoleAPICalled" and params["type"] in ("error", "assert"):
                found.append(" ".join(str(a.get("value", a.get("description", "")))
                                      for a in params["args"]))
            elif method == "Log.entryAdded" and params["entry"]["level"] == "error":
                found.append(params["entry"]["text"])
        return found


PROBE = """
(async () => {
  const groups = %(groups)s;
  const node = (names) => {
    let n = viewer.scene_tree;
    for (const k of names) { n = n.children[k]; if (!n) return null; }
    return n;
  };
  const drawn = (n) => {
    const out = [];
    if (n) n.object.traverse(o => { if ((o.isMesh || o.isPoints) && o.visible) out.push(o); });
    return out;
  };
  // The page decodes its embedded commands asynchronously: wait for the last ones.
  const t0 = performance.now();
  while (!(%(ready)s)) {
    if (performance.now() - t0 > 60000) throw new Error("the replay's scene never loaded");
    await new Promise(r => setTimeout(r, 50));
  }
  if (viewer.animator.actions.length > 0) {
    viewer.animator.pause();
    viewer.animator.seek(%(seek_s)s);
  }
  viewer.scene.updateMatrixWorld(true);
  const camera = viewer.camera;
  viewer.controls.update();
  camera.updateMatrixWorld(true);
  const THREE = MeshCat.THREE;
  const solids = [...drawn(node(["drake"])), ...drawn(node(["replay"]))].filter(o => o.isMesh);
  const owner = new Map();
  const result = {groups: {}};
  for (const [name, path] of Object.entries(groups)) {
    const objects = drawn(node(path));
    objects.forEach(o => owner.set(o, name));
    result.groups[name] = {drawn: objects.length, points: objects.filter(o => o.isPoints)
      .reduce((s, o) => s + o.geometry.attributes.position.count, 0)};
  }
  const raycaster = new THREE.Raycaster();
  for (const [name, path] of Object.entries(groups)) {
    const objects = drawn(node(path));
    const meshes = objects.filter(o => o.isMesh);
    let inView = 0, seen = 0;
    for (const object of objects) {
      const centre = new THREE.Box3().setFromObject(object).getCenter(new THREE.Vector3());
      const ndc = centre.clone().project(camera);
      if (Math.abs(ndc.x) <= 1 && Math.abs(ndc.y) <= 1 && Math.abs(ndc.z) < 1) inView++;
      if (!object.isMesh) continue;
      raycaster.setFromCamera(new THREE.Vector2(ndc.x, ndc.y), camera);
      const hit = raycaster.intersectObjects(solids, false)[0];
      if (hit && owner.get(hit.object) === name) seen++;
    }
    Object.assign(result.groups[name], {meshes: meshes.length, in_view: inView, seen: seen});
  }
  const actions = viewer.animator.actions;
  result.animation = {
    tracks: actions.length,
    frames: Math.max(0, ...actions.map(a => Math.max(...a.getClip().tracks.map(t => t.times.length)))),
    duration_s: viewer.animator.duration,
  };
  const tool = node(["drake", "visualizer", "tool"]);
  const toolAction = tool && actions.find(a => { let o = a.getRoot(); while (o) { if (o === tool.object) return true; o = o.parent; } return false; });
  if (toolAction) {
    const values = toolAction.getClip().tracks.find(t => t.name.endsWith("position")).values;
    const first = [values[0], values[1], values[2]];
    let travel = 0;
    for (let i = 0; i < values.length; i += 3)
      travel = Math.max(travel, Math.hypot(values[i] - first[0], values[i + 1] - first[1],
                                           values[i + 2] - first[2]));
    result.animation.tool_travel_m = travel;
  }
  viewer.set_dirty();
  return result;
})()
"""


RUN_LOADED = 'node(["replay"]) && viewer.animator.actions.length > 0'
"""A run's replay has loaded: the replay's drawings and the animation are in."""


def probe(page: Page, seek_s: float = 0.0, ready: str = RUN_LOADED) -> dict:
    """What the page's Meshcat holds and what its camera sees at animation time seek_s,
    once the JavaScript condition ``ready`` holds. Per group of GROUPS: drawn (meshes and
    point sets), points, meshes, in_view (parts whose centre is in the camera's view),
    seen (meshes whose centre a ray from the camera reaches before anything else)."""
    return page.evaluate(PROBE % {"groups": json.dumps(GROUPS), "seek_s": float(seek_s),
                                  "ready": ready}, timeout_s=120.0)


def pixels_of(png: Path, channel: int) -> int:
    """Pixels of a screenshot in which ``channel`` (0 red: the trace, 1 green: the
    planned paths) is bright and dominates the other two, lit or shaded."""
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB")).astype(int)
    others = np.delete(rgb, channel, axis=2)
    main = rgb[..., channel]
    return int(np.count_nonzero((main > 80) & np.all(main[..., None] > 1.6 * others, axis=2)))


def run_cli(out: Path, duration_s: float, timeout_s: float = 600.0) -> Path:
    """``uuv-drake run barrel_cleaning`` for ``duration_s`` (no plots, no diagram.svg)
    into ``out``; its recording.html."""
    done = subprocess.run(
        [sys.executable, "-m", "uuv_drake.cli", "run", "barrel_cleaning", "--duration",
         str(duration_s), "--quiet", "--out", str(out), "--set", "output.plots=false",
         "--set", "output.diagram_svg=false"],
        check=False, capture_output=True, text=True, timeout=timeout_s)
    assert done.returncode == 0, done.stderr[-3000:]
    return out / "recording.html"


def look_at(browser: DevTools, html: Path, png: Path, ready: str = RUN_LOADED):
    """Open ``html`` in a new tab, probe it at animation time 0 and save a screenshot
    (its path printed); no JavaScript error by then. Returns (page, probe, png)."""
    page = Page(browser, html)
    seen = probe(page, seek_s=0.0, ready=ready)
    shot = page.screenshot(png)
    print(f"screenshot: {shot}")
    assert page.errors() == []
    return page, seen, shot


@pytest.fixture(scope="module")
def browser():
    devtools = DevTools()
    yield devtools
    devtools.close()


# The browser tests.

SHORT_RUN_S = 4.0
"""The default experiment's first seconds: identified, paths planned, the arm stowed."""


@needs_chromium
def test_default_replay_opens_on_the_whole_work(tmp_path_factory, browser):
    """The default run's replay: no JavaScript error; vehicle, arm, tool, barrel and the
    planned paths in the scene and in the default view, none hidden behind the hull;
    one animation frame per publish period; a screenshot."""
    out = tmp_path_factory.mktemp("replay")
    page, seen, shot = look_at(browser, run_cli(out / "run", SHORT_RUN_S), out / "replay.png")

    groups = seen["groups"]
    for name in ("vehicle", "arm", "tool", "barrel", "planned"):
        assert groups[name]["meshes"] > 0, f"no {name} in the replay's scene"
        assert groups[name]["in_view"] == groups[name]["meshes"], \
            f"{name}: {groups[name]['in_view']} of {groups[name]['meshes']} parts in view"
    assert groups["planned"]["meshes"] == 2  # longitudinal and transverse
    # Rays from the camera to each part's centre: the arm's 9 parts and the tool are
    # seen, not the hull's flank in front of them (the replay's old default view: 0).
    assert groups["arm"]["seen"] >= 0.6 * groups["arm"]["meshes"], groups["arm"]
    assert groups["tool"]["seen"] >= 1, groups["tool"]
    assert groups["barrel"]["seen"] == groups["barrel"]["meshes"], groups["barrel"]
    assert groups["vehicle"]["seen"] >= 1, groups["vehicle"]
    assert groups["trace"]["drawn"] == 0  # the tool has not touched yet

    animation = seen["animation"]
    assert animation["tracks"] >= 10  # every moving body
    publish_period_s = load_scenario("barrel_cleaning").output.publish_period_s
    assert animation["frames"] >= 0.9 * SHORT_RUN_S / publish_period_s
    assert animation["duration_s"] == pytest.approx(SHORT_RUN_S, abs=0.1)
    assert pixels_of(shot, 1) > 50, "the planned paths are not drawn in the screenshot"
    page.close()


REPLAY_BUDGET_BYTES = 10.5e6
"""The default run's replay opens in a few seconds below about 10 MB (docs/replay.md)."""


@pytest.mark.slow
@needs_chromium
def test_full_default_replay(tmp_path_factory, browser):
    """The whole default run (150 s, about 10 minutes): its replay stays within the size
    budget, opens without a JavaScript error, the tool moves in the animation and its
    trace on the barrel is drawn, and the default view still shows the work."""
    out = tmp_path_factory.mktemp("replay_full")
    html = run_cli(out / "run", 150.0, timeout_s=3600.0)
    size = html.stat().st_size
    print(f"replay: {size / 1e6:.1f} MB")
    assert size < REPLAY_BUDGET_BYTES
    page, seen, shot = look_at(browser, html, out / "replay_full.png")
    groups = seen["groups"]
    assert groups["trace"]["drawn"] == 1 and groups["trace"]["points"] >= 100, groups["trace"]
    assert groups["trace"]["in_view"] == 1
    for name in ("vehicle", "arm", "tool", "barrel"):
        assert groups[name]["in_view"] == groups[name]["meshes"] > 0, groups[name]
    assert groups["arm"]["seen"] >= 0.6 * groups["arm"]["meshes"], groups["arm"]
    assert seen["animation"]["tool_travel_m"] > 0.2  # stowed to starboard, then the barrel
    assert pixels_of(shot, 0) > 100, "the trace is not drawn in the screenshot"
    page.close()


@needs_chromium
def test_paths_and_trace_as_chromium_draws_them(tmp_path, browser):
    """The replay's drawings alone (no run): two paths as tubes and a trace of contact
    points over a barrel-sized arc, in the default view, in the screenshot's colours."""
    from pydrake.geometry import Meshcat

    # The default barrel's top (axis along x at z = -1.22, radius 0.29 m); the paths
    # drawn as write_recording draws them, PLANNED_PATH_LIFT_M out of the surface.
    angle = np.linspace(-0.8, 0.8, 120)
    outward = np.stack([np.zeros_like(angle), np.sin(angle), np.cos(angle)], axis=1)
    arc = np.array([0.85, 0.0, -1.22]) + 0.29 * outward
    line = np.stack([np.linspace(0.7, 1.0, 60), np.zeros(60), np.full(60, -0.93)], axis=1)
    contact = np.zeros((10, len(angle)))
    contact[3:6] = arc.T
    contact[6] = angle < 0.3  # the tool lifted off before the arc's end
    contact[7:10] = outward.T
    trace = tool_trace_points(contact)
    paths = {"longitudinal": line + [0.0, 0.0, PLANNED_PATH_LIFT_M],
             "transverse": arc + PLANNED_PATH_LIFT_M * outward}
    meshcat = Meshcat()
    draw_replay_overlays(meshcat, paths, trace)
    set_replay_view(meshcat, np.vstack([line, arc]))
    html = tmp_path / "drawings.html"
    html.write_text(meshcat.StaticHtml())
    page, seen, shot = look_at(browser, html, tmp_path / "drawings.png",
                               ready='node(["replay", "tool_trace"])')
    groups = seen["groups"]
    assert groups["planned"]["meshes"] == 2 and groups["planned"]["in_view"] == 2
    assert groups["trace"]["drawn"] == 1 and groups["trace"]["in_view"] == 1
    assert groups["trace"]["points"] == len(trace) > 50
    assert pixels_of(shot, 0) > 200, "the trace is not drawn in the screenshot"
    assert pixels_of(shot, 1) > 200, "the planned paths are not drawn in the screenshot"
    page.close()


# The drawing helpers, without a browser.

def test_tool_trace_keeps_touching_points_lifted_and_thinned():
    contact = np.zeros((10, 6))
    contact[3] = [0.0, 0.0005, 0.001, 0.003, 0.010, 0.5]  # x of the contact point
    contact[6] = [1, 1, 1, 1, 1, 0]  # the last sample does not touch
    contact[9] = 1.0  # outward normal +z
    points = tool_trace_points(contact)
    # 0.0005 and 0.001 lie within TRACE_SPACING_M of the kept 0.0; 0.5 did not touch.
    assert TRACE_SPACING_M == pytest.approx(0.002)
    np.testing.assert_allclose(points[:, 0], [0.0, 0.003, 0.010])
    np.testing.assert_allclose(points[:, 2], TRACE_LIFT_M)
    assert tool_trace_points(np.zeros((10, 6))).shape == (0, 3)


def test_tube_surrounds_its_polyline_at_its_radius():
    s = np.linspace(0.0, np.pi, 40)
    arc = np.stack([np.zeros_like(s), 0.3 * np.cos(s), 0.3 * np.sin(s)], axis=1)
    vertices, faces = tube_mesh(arc, 0.004, sides=6)
    assert vertices.shape == (40 * 6, 3)
    assert faces.shape == (2 * 39 * 6, 3)
    assert faces.min() == 0 and faces.max() == len(vertices) - 1
    rings = vertices.reshape(40, 6, 3)
    np.testing.assert_allclose(np.linalg.norm(rings - arc[:, None, :], axis=2), 0.004, rtol=1e-9)
    # Each ring is perpendicular to the arc (its tangent is the x-less circle's).
    tangent = np.stack([np.zeros_like(s), -np.sin(s), np.cos(s)], axis=1)
    offsets = rings - arc[:, None, :]
    assert np.max(np.abs(np.einsum("kij,kj->ki", offsets, tangent))) < 2e-4


def test_default_view_sees_every_point_from_its_side():
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.2, -0.6, -1.5], [1.4, 0.6, -0.4], size=(200, 3))
    camera, target = default_view(points)
    np.testing.assert_allclose(target, 0.5 * (points.min(0) + points.max(0)))
    direction = np.asarray(REPLAY_VIEW_FROM_W) / np.linalg.norm(REPLAY_VIEW_FROM_W)
    np.testing.assert_allclose((camera - target) / np.linalg.norm(camera - target), direction)
    view = (target - camera) / np.linalg.norm(target - camera)
    rays = points - camera
    angles = np.degrees(np.arccos(rays @ view / np.linalg.norm(rays, axis=1)))
    assert angles.max() < MESHCAT_FOV_DEG / 2
