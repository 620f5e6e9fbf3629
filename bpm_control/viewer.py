"""The arm in the browser: Pinocchio's MeshcatVisualizer on the URDF's <visual> geometry, with the
table, the target and the faulty joints' links coloured; recorded trajectories replay live or as a
standalone HTML animation (no server needed to watch it)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bpm_control.models import Arm, FaultSet
from bpm_control.models.scene import WORKSPACE_X, WORKSPACE_Y

FAULTY_RGBA = [0.85, 0.1, 0.1, 1.0]
TABLE_RGBA = 0xBBBBBB
TARGET_RGBA = 0x22AA22
CAMERA_POSITION = [0.75, 0.55, 0.55]  # meshcat's camera frame is y-up: (x, z, −y) of the world


@dataclass
class Trajectory:
    """Physical joint angles per policy period of one episode, with its target and label."""

    label: str
    q: list[np.ndarray] = field(default_factory=list)
    target: np.ndarray = field(default_factory=lambda: np.zeros(3))
    success: bool = False


def record(policy, env, seed: int, label: str) -> Trajectory:
    """One episode of `policy` on `env` (a ReachEnv), the DART skeleton's angles after each period."""
    obs, _ = env.reset(seed=seed)
    traj = Trajectory(label, [env.plant.skeleton.getPositions().copy()], env.target.copy())
    done, info = False, {}
    while not done:
        obs, _, terminated, truncated, info = env.step(policy(obs))
        traj.q.append(env.plant.skeleton.getPositions().copy())
        done = terminated or truncated
    traj.success = bool(info["is_success"])
    return traj


class ArmViewer:
    """A meshcat scene of the arm (starts a meshcat server unless given `zmq_url`)."""

    def __init__(self, zmq_url: str | None = None, arm: Arm | None = None) -> None:
        try:
            import meshcat.geometry as g
            import pinocchio as pin
            from pinocchio.visualize import MeshcatVisualizer
        except ImportError as exc:
            raise ValueError("the viewer needs meshcat: pip install meshcat") from exc
        self.arm = arm if arm is not None else Arm.default()
        urdf = str(self.arm.urdf_path)
        model, collision, visual = pin.buildModelsFromUrdf(urdf, str(Path(urdf).parent))
        self.model, self.visual = model, visual
        self.viz = MeshcatVisualizer(model, collision, visual)
        self.viz.initViewer(zmq_url=zmq_url, open=False)
        self.viz.loadViewerModel(rootNodeName="arm")
        x0, x1 = WORKSPACE_X[0] - 0.25, WORKSPACE_X[1] + 0.1
        y0, y1 = WORKSPACE_Y[0] - 0.15, WORKSPACE_Y[1] + 0.15
        table = self.viz.viewer["scene/table"]
        table.set_object(g.Box([x1 - x0, y1 - y0, 0.01]), g.MeshLambertMaterial(color=TABLE_RGBA))
        table.set_transform(_translation([(x0 + x1) / 2, (y0 + y1) / 2, -0.005]))
        self.viz.viewer["scene/target"].set_object(g.Sphere(0.01), g.MeshLambertMaterial(color=TARGET_RGBA))
        self.viz.viewer["/Cameras/default/rotated/<object>"].set_property("position", CAMERA_POSITION)
        # meshcat's own grid and axes sit at its origin, not at the table: the table is the floor here
        self.viz.viewer["/Grid"].set_property("visible", False)
        self.viz.viewer["/Axes"].set_property("visible", False)
        self._pin = pin

    @property
    def url(self) -> str:
        return self.viz.viewer.url()

    def colour_faults(self, faults: FaultSet) -> None:
        """The links that faulty joints move, in red."""
        joints = {self.model.getJointId(self.arm.joint_names[j - 1]) for j in faults.joints}
        for geom in self.visual.geometryObjects:
            if geom.parentJoint in joints:
                node = self.viz.getViewerNodeName(geom, self._pin.GeometryType.VISUAL)
                self.viz.viewer[node].set_property("color", FAULTY_RGBA)

    def show(self, q: np.ndarray, target: np.ndarray | None = None) -> None:
        self.viz.display(np.asarray(q, float))
        if target is not None:
            self.viz.viewer["scene/target"].set_transform(_translation(target))

    def replay(self, trajectories: list[Trajectory], period: float = 0.05) -> None:
        """Play the trajectories one after another at their real pace."""
        for traj in trajectories:
            for q in traj.q:
                self.show(q, traj.target)
                time.sleep(period)

    def write_animation(self, trajectories: list[Trajectory], path: str | Path, fps: int = 20) -> Path:
        """A standalone HTML file that replays the trajectories in any browser (meshcat's static
        export: the scene and the animation travel inside the file)."""
        from meshcat.animation import Animation

        anim = Animation(default_framerate=fps)
        frame = 0
        for traj in trajectories:
            for q in traj.q:
                with anim.at_frame(self.viz.viewer, frame) as f:
                    self._pin.forwardKinematics(self.model, self.viz.data, np.asarray(q, float))
                    self._pin.updateGeometryPlacements(
                        self.model, self.viz.data, self.visual, self.viz.visual_data
                    )
                    for k, geom in enumerate(self.visual.geometryObjects):
                        node = self.viz.getViewerNodeName(geom, self._pin.GeometryType.VISUAL)
                        f[node].set_transform(self.viz.visual_data.oMg[k].homogeneous)
                    f["scene/target"].set_transform(_translation(traj.target))
                frame += 1
        self.viz.viewer.set_animation(anim, play=True, repetitions=1000)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.viz.viewer.static_html())
        return path


def _translation(p) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = np.asarray(p, float)
    return T


def view_repair(
    fault: str | None = None,
    seed: int = 0,
    episodes: int = 10,
    html: str | Path | None = None,
    hold: float = 0.0,
    progress: bool = True,
) -> dict:
    """π0 before and BPM after `episodes` adaptation episodes on the same fresh target, in the
    browser (the faulty joints' links red) and, with `html`, as a standalone animation file."""
    from bpm_control.demo import pick_failing_fault
    from bpm_control.learning import BPM, ReachEnv, load_pretrained
    from bpm_control.learning.common.seeds import evaluation_episode_seed

    prior = load_pretrained()
    faults = FaultSet.parse(fault) if fault is not None else pick_failing_fault(prior, seed)[0]
    viewer = ArmViewer()  # the server first: the URL is printed before the work
    if progress:
        print(f"viewer: {viewer.url}", flush=True)
    env = ReachEnv(faults=faults)
    target_seed = evaluation_episode_seed(seed, 0)
    before = record(prior.act, env, target_seed, "π0 before")
    agent = BPM(prior, seed=seed)
    agent.learn(ReachEnv(faults=faults, seed=seed), episodes, progress=progress)
    after = record(agent.act, env, target_seed, f"after {episodes} BPM episodes")
    viewer.colour_faults(faults)
    out = {
        "faults": str(faults),
        "url": viewer.url,
        "before_success": before.success,
        "after_success": after.success,
    }
    if html is not None:
        out["html"] = str(viewer.write_animation([before, after], html))
    deadline = time.monotonic() + hold
    viewer.replay([before, after])
    while time.monotonic() < deadline:
        viewer.replay([before, after])
    return out
