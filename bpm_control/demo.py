"""The demo, the main job: a sudden fault, π0 before, BPM adapting, what it deploys after, and a grasp."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from bpm_control.campaign.report import write_json_atomic
from bpm_control.learning.tasks.policy import Deployable, Policy, policy_on
from bpm_control.learning.tasks.success import SUCCESS_POSITION_M
from bpm_control.models import FaultSet
from bpm_control.provenance import now_utc, provenance

SCREEN_CANDIDATES = 8  # faults tried when none is given ...
SCREEN_TARGETS = 5  # ... each on this many targets (not the evaluation's)
SCREEN_MAX_SUCCESS = 0.4  # the first on which π0 does no better than this is the demo's fault
ANIMATION_EVERY = 2  # policy steps per frame of the before / after animation (10 frames a second)


def pick_failing_fault(prior, seed: int, progress: bool = False) -> tuple[FaultSet, list[dict]]:
    """A single-joint fault on which π0 fails (so the demo shows a repair), and what was screened."""
    from bpm_control.learning import ReachEnv, evaluate
    from bpm_control.learning.common.seeds import ORACLE_TRIAL_OFFSET

    rng = np.random.default_rng(seed)
    screened = []
    for _ in range(SCREEN_CANDIDATES):
        faults = FaultSet.sample(str(rng.choice(["frozen", "offset"])), 1, rng)
        env = ReachEnv(faults=faults)
        if progress:
            print(f"  screening {faults}: π0 on {SCREEN_TARGETS} other targets", flush=True)
        rate = evaluate(prior.act, env, SCREEN_TARGETS, seed=seed + ORACLE_TRIAL_OFFSET, progress=progress)[
            "success_rate"
        ]
        screened.append({"faults": str(faults), "pi0_success": rate})
        if rate <= SCREEN_MAX_SUCCESS:
            return faults, screened
    worst = min(screened, key=lambda c: c["pi0_success"])
    return FaultSet.parse(worst["faults"]), screened


def bpm_demo(
    fault: str | None = None,
    episodes: int = 10,
    eval_episodes: int = 10,
    seed: int = 0,
    out: str | Path | None = None,
    progress: bool = True,
) -> dict:
    """Before/after reach errors on the same fresh targets, BPM's adaptation curve, and a grasp.
    Without `fault`, a single-joint fault on which π0 fails is picked (screened on other targets)."""
    from bpm_control.learning import BPM, ReachEnv, evaluate, load_pretrained
    from bpm_control.learning.tasks.grasp import grasp_and_lift

    t0, started = time.perf_counter(), now_utc()
    prior = load_pretrained()
    if fault is not None:
        faults, screened = FaultSet.parse(fault), []
    else:
        faults, screened = pick_failing_fault(prior, seed, progress)
    say = print if progress else (lambda *_, **__: None)
    say(f"  π0 under {faults} on {eval_episodes} fresh targets", flush=True)
    before = evaluate(prior.act, ReachEnv(faults=faults), eval_episodes, seed=seed, progress=progress)
    agent = BPM(prior, seed=seed)
    curve = agent.learn(ReachEnv(faults=faults, seed=seed), episodes, progress=progress)
    eval_env = ReachEnv(faults=faults)
    say("  after BPM, the same targets", flush=True)
    after = evaluate(agent.policy(eval_env), eval_env, eval_episodes, seed=seed, progress=progress)
    say("  grasp and lift in DART", flush=True)
    grasp = grasp_and_lift(agent, faults, seed=seed)  # its reach: what BPM deploys on the grasp's env
    report = {
        "faults": str(faults),
        "seed": seed,
        "adaptation_episodes": episodes,
        "screened": screened,
        "before_success": before["success_rate"],
        "after_success": after["success_rate"],
        "before": {
            "success_rate": before["success_rate"],
            "median_error_m": before["median_position_error_m"],
            "errors_m": [e["position_error_m"] for e in before["episodes"]],
        },
        "after": {
            "success_rate": after["success_rate"],
            "median_error_m": after["median_position_error_m"],
            "errors_m": [e["position_error_m"] for e in after["episodes"]],
        },
        "adaptation": [{k: e[k] for k in ("episode", "return", "success", "accept_rate")} for e in curve],
        "grasp": {**grasp, "lift_height_m": grasp.get("object_rise_m")},
        "contacts_after": {"self": after["self_contacts"], "table": after["table_contacts"]},
    }
    if out is not None:
        out = Path(out)
        say("  recording demo.gif", flush=True)
        report["animation"] = str(record_before_after(prior.act, agent, faults, seed, out / "demo.gif"))
    report["wall_s"] = time.perf_counter() - t0
    report["provenance"] = provenance(started)
    if out is not None:
        write_json_atomic(report, out / "demo.json")
        _plot(report, out / "demo.png")
    return report


def record_before_after(
    before: Policy | Deployable, after: Policy | Deployable, faults: FaultSet, seed: int, path: str | Path
) -> Path:
    """One reach toward the same fresh target under `faults`: π0 on the left, the adapted policy (or
    what an agent deploys) on the right, side by side in a GIF (the env's offscreen rgb_array
    frames, each labelled with its policy and the fault, written with imageio)."""
    import imageio.v3 as iio

    from bpm_control.learning import ReachEnv
    from bpm_control.learning.common.files import atomic_write

    halves, frame_ms = [], 0
    for shown, label in ((before, "π0"), (after, "after BPM")):
        env = ReachEnv(faults=faults, render_mode="rgb_array")
        env.render_caption = f"{label} · {faults}"
        policy = policy_on(shown, env)
        frame_ms = int(1000 * env.config.policy_dt * ANIMATION_EVERY)
        obs, _ = env.reset(seed=seed)
        frames, done, step = [env.render()], False, 0
        while not done:
            obs, _, terminated, truncated, _ = env.step(policy(obs))
            done, step = terminated or truncated, step + 1
            if step % ANIMATION_EVERY == 0 or done:
                frames.append(env.render())
        env.close()
        halves.append(frames)
    length = max(map(len, halves))
    halves = [h + [h[-1]] * (length - len(h)) for h in halves]  # the shorter one holds its last frame
    frames = np.stack([np.concatenate(pair, axis=1) for pair in zip(*halves)])
    path = Path(path)
    atomic_write(path, lambda f: iio.imwrite(f, frames, extension=".gif", duration=frame_ms, loop=0))
    return path


def _plot(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    b, a = np.array(report["before"]["errors_m"]) * 100, np.array(report["after"]["errors_m"]) * 100
    x = np.arange(len(b))
    ax.bar(x - 0.2, b, 0.4, label=f"π0 before ({report['before']['success_rate']:.0%} success)")
    ax.bar(x + 0.2, a, 0.4, label=f"after BPM ({report['after']['success_rate']:.0%} success)")
    ax.axhline(
        100 * SUCCESS_POSITION_M,
        color="k",
        linestyle="--",
        linewidth=1,
        label=f"{100 * SUCCESS_POSITION_M:g} cm success threshold",
    )
    ax.set_xlabel("fresh target")
    ax.set_ylabel("final position error [cm]")
    ax.set_title(f"{report['faults']}: {report['adaptation_episodes']} adaptation episodes")
    ax.set_xticks(x)
    # below the axes, where no bar can be
    ax.legend(fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2, frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def hardware_reach(
    port: str, seed: int = 0, realtime: bool = True, config: str | None = None, plant=None
) -> dict:
    """π0 reaching one target through the QP layer (leading set-points) on a Dynamixel bus — the
    same ReachEnv as in DART, the hand pose from FK of the encoders (no camera on the bus)."""
    from bpm_control.hardware import DynamixelPlant
    from bpm_control.learning import load_pretrained
    from bpm_control.learning.tasks.reach_env import ReachEnv

    agent = load_pretrained()
    plant = plant if plant is not None else DynamixelPlant(port, realtime=realtime, config=config)
    try:
        env = ReachEnv(plant=plant)
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs))
            done = terminated or truncated
        hand, _, source = env.hand_pose()
        return {
            "target": env.target.tolist(),
            "final_hand": hand.tolist(),
            "error_m": info["position_error_m"],
            "success": bool(info["is_success"]),
            "hand_pose_source": source,
            "servo_errors": env.last_measurement.servo_errors,
            "servo_health": env.last_measurement.servo_health,
        }
    finally:
        plant.close()


def print_demo(report: dict) -> None:
    print(f"fault {report['faults']} (seed {report['seed']})")
    print(
        f"  π0 before:  success {report['before']['success_rate']:.0%}, median error "
        f"{100 * report['before']['median_error_m']:.1f} cm"
    )
    curve = " ".join("S" if e["success"] else "." for e in report["adaptation"])
    print(f"  BPM adapting ({report['adaptation_episodes']} episodes): {curve}")
    print(
        f"  after BPM:  success {report['after']['success_rate']:.0%}, median error "
        f"{100 * report['after']['median_error_m']:.1f} cm; "
        f"DART contacts {json.dumps(report['contacts_after'])}"
    )
    g = report["grasp"]
    print(
        f"  grasp: reached {g['reached']}, object rose {100 * g['object_rise_m']:.1f} cm -> "
        f"{'lifted' if g['lifted'] else 'not lifted'}"
    )
    if "animation" in report:
        print(f"  animation (π0 left, after BPM right) {report['animation']}")
    print(f"  wall time {report['wall_s']:.0f} s")
