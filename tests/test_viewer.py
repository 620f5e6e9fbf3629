"""The arm in the browser: meshcat serves the scene, headless Chromium draws it (skipped where
there is no Chromium or no meshcat)."""

import shutil
import subprocess

import numpy as np
import pytest

from bpm_control.models import HOME, FaultSet

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="no Chromium installed (apt-get install chromium)")
meshcat = pytest.importorskip("meshcat")


def screenshot(url: str, path) -> np.ndarray:
    import matplotlib.image as mpimg

    subprocess.run(
        [
            CHROMIUM,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--window-size=640,480",
            "--virtual-time-budget=6000",
            f"--screenshot={path}",
            url,
        ],
        capture_output=True,
        timeout=120,
        check=True,
    )
    return mpimg.imread(path)[..., :3]


def changed(a: np.ndarray, b: np.ndarray) -> int:
    return int((np.abs(a - b).sum(axis=-1) > 0.05).sum())


def test_the_arm_is_drawn_in_the_browser_and_follows_its_pose(tmp_path):
    from bpm_control.viewer import ArmViewer

    viewer = ArmViewer()
    viewer.colour_faults(FaultSet.parse("frozen:3"))
    viewer.show(HOME, [0.25, 0.0, 0.05])
    home = screenshot(viewer.url, tmp_path / "home.png")
    q = HOME.copy()
    q[0] += 0.8
    q[1] += 0.6
    viewer.show(q)
    moved = screenshot(viewer.url, tmp_path / "moved.png")
    viewer.viz.viewer["arm"].set_property("visible", False)
    empty = screenshot(viewer.url, tmp_path / "empty.png")
    assert changed(moved, empty) > 1500  # the arm's pixels are there ...
    assert changed(home, moved) > 1000  # ... and they move with its joints
    assert largest_region_share(home, empty) >= 0.97  # ... and they draw one connected arm


def largest_region_share(shown: np.ndarray, empty: np.ndarray) -> float:
    """The share of the arm's pixels (where the picture differs from the scene without the arm) in
    their largest 8-connected region: servos drawn apart from each other make several regions."""
    from scipy import ndimage

    arm = np.abs(shown - empty).sum(axis=-1) > 0.05
    labels, count = ndimage.label(arm, structure=np.ones((3, 3)))
    sizes = np.bincount(labels.ravel())[1:]
    return float(sizes.max() / sizes.sum()) if count else 0.0


def test_the_animation_file_holds_the_trajectories(tmp_path):
    from bpm_control.viewer import ArmViewer, Trajectory

    target = np.array([0.25, 0.0, 0.05])
    sizes = []
    for frames in (5, 25):
        viewer = ArmViewer()
        poses = [HOME + 0.02 * k for k in range(frames)]
        path = viewer.write_animation([Trajectory("before", poses, target)], tmp_path / f"a{frames}.html")
        sizes.append(path.stat().st_size)
    assert sizes[0] > 20_000  # the scene travels inside the file ...
    assert sizes[1] > sizes[0] + 5_000  # ... and so does every frame of the trajectory
