"""Benchmarks (printed as JSON by `bpm-control bench`): DART, Pinocchio, the QP step, pink as peer."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pinocchio as pin
from qpsolvers import available_solvers

from bpm_control.controllers import QPController
from bpm_control.controllers.solver import SolverFailure
from bpm_control.models import HOME, Arm, FaultSet
from bpm_control.provenance import now_utc, provenance
from bpm_control.sim import DartPlant

POLICY_PERIOD = 0.05


def _stats(samples_s: list[float]) -> dict[str, float]:
    us = np.asarray(samples_s) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)), "n": int(len(us))}


def _time_calls(fn: Callable[[], object], n: int) -> dict[str, float]:
    for _ in range(min(50, n)):
        fn()
    samples = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - t)
    return _stats(samples)


def _wandering_targets(arm: Arm, steps: int, seed: int = 0) -> list[np.ndarray]:
    """A smooth sweep through the workspace, with folds toward the arm and the table."""
    rng = np.random.default_rng(seed)
    waypoints = [
        HOME + rng.uniform(-0.8, 0.8, arm.nq) * (arm.upper - arm.lower) / 6 for _ in range(steps // 100 + 2)
    ]
    return [waypoints[k // 100] for k in range(steps)]


def bench_dart(arm: Arm, steps: int) -> dict:
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    stats = _time_calls(plant.step, steps)
    stats["dt_s"] = plant.dt
    stats["sim_substeps"] = plant.substeps
    stats["real_time_factor"] = plant.dt / (stats["median_us"] * 1e-6)
    return stats


def bench_pinocchio(arm: Arm, n: int) -> dict:
    model, data = arm.model, arm.data
    q, v = HOME.copy(), np.full(arm.nq, 0.1)
    fid = model.getFrameId(arm.ee_frame)
    return {
        "forward_kinematics": _time_calls(lambda: pin.framesForwardKinematics(model, data, q), n),
        "frame_jacobian": _time_calls(
            lambda: pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL_WORLD_ALIGNED), n
        ),
        "rnea": _time_calls(lambda: pin.rnea(model, data, q, v, v), n),
        "crba": _time_calls(lambda: pin.crba(model, data, q), n),
        f"collision_distances_{len(arm.collision_pairs)}_pairs": _time_calls(
            lambda: arm.collision_distances(q), n
        ),
    }


def bench_controller(
    arm: Arm, solver: str, steps: int, estimator: str | None = "default", faults: str = "none"
) -> dict:
    """One controller step split by part, with the fault estimator (default) or blind (None)."""
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    plant.inject(FaultSet.parse(faults))
    controller = QPController(arm, dt=plant.dt, solver=solver, estimator=estimator)
    parts: dict[str, list[float]] = {
        "estimator": [],
        "dynamics": [],
        "distances": [],
        "build": [],
        "solve": [],
    }
    total, rows, statuses = [], [], []
    for target in _wandering_targets(arm, steps):
        t = time.perf_counter()
        r = controller.solve(m, target)
        total.append(time.perf_counter() - t)
        statuses.append(r.status)
        for key, value in r.timings.items():
            parts[key].append(value)
        rows.append(len(r.active_pairs))
        plant.apply(r.command)
        m = plant.step()
    out = {"step": _stats(total), **{k: _stats(v) for k, v in parts.items()}}
    errors = statuses.count("solver_error")
    if errors == len(statuses):  # timing a backend that raises every time measures nothing
        raise SolverFailure(
            f"every QP solve of the {solver} bench failed ({errors} of {len(statuses)}): "
            f"{controller.qp.first_error}"
        )
    out["solver_errors"], out["brakes"] = errors, statuses.count("brake")
    out["recoveries"] = statuses.count("recovery")
    out["mean_active_margin_rows"] = float(np.mean(rows))
    out["estimator_mode"] = "on" if estimator is not None else "off (blind)"
    out["faults"] = faults
    return out


def bench_env(policy_steps: int) -> dict:
    """Policy steps per second of the reach env with π0 acting (inference with no autograd, torch
    on one thread): 10 controller steps with the estimator, DART, the observation, the policy."""
    import torch

    from bpm_control.learning.ddpg.shipped import load_pretrained
    from bpm_control.learning.tasks.reach_env import ReachEnv

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        pi0 = load_pretrained()
        env = ReachEnv(seed=0)
        obs, _ = env.reset(seed=0)
        t = time.perf_counter()
        for _ in range(policy_steps):
            obs, _, terminated, truncated, _ = env.step(pi0.act(obs))
            if terminated or truncated:
                obs, _ = env.reset()
        elapsed = time.perf_counter() - t
    finally:
        torch.set_num_threads(threads)
    return {"policy_steps_per_s": policy_steps / elapsed, "policy_steps": policy_steps, "policy": "pi0"}


def bench_policy_step(arm: Arm, policy_steps: int) -> dict:
    """Wall time of one 50 ms policy period: the inner QP + DART loop (what the env pays per step)."""
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(arm, dt=plant.dt)
    inner = int(round(POLICY_PERIOD / plant.dt))
    targets = _wandering_targets(arm, policy_steps * 10)
    samples = []
    for k in range(policy_steps):
        t = time.perf_counter()
        for _ in range(inner):
            plant.apply(controller.command(m, targets[10 * k]))
            m = plant.step()
        samples.append(time.perf_counter() - t)
    out = _stats(samples)
    out["inner_steps"] = inner
    out["real_time_factor"] = POLICY_PERIOD / (out["median_us"] * 1e-6)
    return out


def pink_stepper(arm: Arm, solver: str = "daqp") -> tuple[Callable[[np.ndarray], None], str] | None:
    """One pink `solve_ik` step toward a target (configuration + velocity limits and its
    self-collision barrier on the same arm and pairs: the peer for one safety-layer step), and
    pink's version; None when pink is not installed."""
    try:
        import pink
        from pink.barriers import SelfCollisionBarrier
        from pink.limits import ConfigurationLimit, VelocityLimit
        from pink.tasks import FrameTask, PostureTask
    except ImportError:
        return None
    dt = DartPlant(arm, with_object=False).dt
    cdata = pin.GeometryData(arm.geometry)
    config = pink.Configuration(
        arm.model, arm.model.createData(), HOME.copy(), collision_model=arm.geometry, collision_data=cdata
    )
    task = FrameTask(arm.ee_frame, position_cost=1.0, orientation_cost=0.5)
    posture = PostureTask(cost=1e-3)
    posture.set_target(HOME)
    limits = [ConfigurationLimit(arm.model), VelocityLimit(arm.model)]
    barrier = SelfCollisionBarrier(n_collision_pairs=len(arm.collision_pairs), d_min=0.01)

    def step(target: np.ndarray) -> None:
        p, _ = arm.ee_pose(target)
        task.set_target(pin.SE3(arm.frame_placement(target).rotation, p))
        try:
            v = pink.solve_ik(config, [task, posture], dt, solver=solver, limits=limits, barriers=[barrier])
        except Exception:  # noqa: BLE001 — pink raises when a limit is already violated
            v = np.zeros(arm.nq)
        config.integrate_inplace(v, dt)

    return step, pink.__version__


def bench_against_pink(arm: Arm, steps: int) -> dict | None:
    """Our controller step (estimator on, daqp, DART closing the loop) and pink's `solve_ik`
    interleaved on the same wandering targets, so that both see the same machine state; the ratio
    of their medians comes from this one run."""
    peer = pink_stepper(arm)
    if peer is None:
        return None
    pink_step, version = peer
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(arm, dt=plant.dt)
    ours, theirs = [], []
    for target in _wandering_targets(arm, steps):
        t = time.perf_counter()
        r = controller.solve(m, target)
        ours.append(time.perf_counter() - t)
        plant.apply(r.command)
        m = plant.step()
        t = time.perf_counter()
        pink_step(target)
        theirs.append(time.perf_counter() - t)
    out = {"ours": _stats(ours), "pink_solve_ik": {**_stats(theirs), "version": version, "solver": "daqp"}}
    out["ours_over_pink_median"] = out["ours"]["median_us"] / out["pink_solve_ik"]["median_us"]
    return out


def run_all(steps: int = 2000) -> dict:
    started = now_utc()
    arm = Arm.default()
    report: dict = {
        "machine_note": "medians on this machine vary by about ±30 % run to run",
        "dart_step": bench_dart(arm, steps),
        "pinocchio": bench_pinocchio(arm, steps),
        "policy_step_50ms": bench_policy_step(arm, max(20, steps // 20)),
        "controller": {},
    }
    for solver in ("daqp", "quadprog", "proxqp", "osqp"):
        if solver in available_solvers:
            report["controller"][solver] = bench_controller(arm, solver, steps)
    report["controller_blind"] = bench_controller(arm, "daqp", steps, estimator=None)
    report["controller_under_fault"] = {
        spec: bench_controller(arm, "daqp", steps, faults=spec) for spec in ("offset:3@45", "imprecise:2@10")
    }
    report["reach_env"] = bench_env(max(50, steps // 10))
    against_pink = bench_against_pink(arm, steps)
    if against_pink is not None:
        report["against_pink_interleaved"] = against_pink
    report["provenance"] = provenance(started)
    return report
