"""The QP safety layer, checked against DART's own collision detector."""

import math

import numpy as np
import pytest
from safety_runs import HOLD, adversarial_case

from bpm_control.controllers import QPController
from bpm_control.sim import HOME, DartPlant, FaultSet, Measurement

STEPS = 10_000  # inner steps per adversarial run (50 s of simulated time at 200 Hz)


def run_closed_loop(arm, plant, controller, targets, steps, hold=HOLD):
    stats = dict(self=0, table=0, over=0.0, tau_ratio=0.0, nan=False, brakes=0)
    m = plant.step()
    for k in range(steps):
        r = controller.solve(m, targets[k // hold])
        plant.apply(r.command)
        m = plant.step()
        stats["self"] += m.self_contacts
        stats["table"] += m.table_contacts
        stats["over"] = max(stats["over"], float(np.max(m.q - arm.upper)), float(np.max(arm.lower - m.q)))
        stats["tau_ratio"] = max(stats["tau_ratio"], float(np.max(np.abs(r.command.tau) / arm.effort_limit)))
        stats["nan"] |= not (np.isfinite(m.q).all() and np.isfinite(r.command.tau).all())
        stats["brakes"] += r.fallback
    return stats, m


def adversarial_run(arm, faults, seed, monitor=True, estimator="default", steps=STEPS):
    r = adversarial_case(str(faults), seed, steps, estimator=estimator, monitor=monitor)
    return {
        "self": r["self"],
        "table": r["table"],
        "over": r["over_limit"],
        "tau_ratio": r["tau_ratio"],
        "nan": r["nan"],
    }


def test_tracks_a_reachable_target_within_a_second(arm):
    plant = DartPlant(arm, with_object=False)
    plant.reset()
    controller = QPController(arm, dt=plant.dt)
    target = HOME + np.array([0.4, -0.3, 0.3, 0.5, -0.4, 0.5, 0.3, 0.01])
    _, m = run_closed_loop(arm, plant, controller, [target], int(1.0 / plant.dt), hold=10**9)
    assert np.abs(m.q - target).max() <= 1e-2


@pytest.mark.parametrize("case", ["healthy", "frozen"])
def test_adversarial_targets_are_made_safe(arm, case):
    faults = FaultSet() if case == "healthy" else FaultSet.sample("frozen", 2, np.random.default_rng(11))
    stats = adversarial_run(arm, faults, seed=2, steps=4_000)  # the families run 10,000 under slow
    assert stats["self"] == 0
    assert stats["table"] == 0
    assert stats["over"] <= 1e-3
    assert stats["tau_ratio"] <= 1.0
    assert not stats["nan"]


@pytest.mark.parametrize("spec", ["offset:3@45", "imprecise:5@10"])
def test_contacts_blind_monitor_estimator(arm, spec):
    """Three ways to plan under a hidden fault: blind, with the mismatch monitor, with the estimator."""
    faults = FaultSet.parse(spec)
    steps = 4_000  # 40 adversarial targets
    blind = adversarial_run(arm, faults, seed=3, monitor=False, estimator=None, steps=steps)
    monitor = adversarial_run(arm, faults, seed=3, monitor=True, estimator=None, steps=steps)
    estimated = adversarial_run(arm, faults, seed=3, steps=steps)
    count = {
        name: r["self"] + r["table"]
        for name, r in (("blind", blind), ("monitor", monitor), ("estimator", estimated))
    }
    print(f"{spec}: contacts {count}")
    assert count["monitor"] <= count["blind"]
    assert count["estimator"] == 0
    for r in (monitor, estimated):
        assert not r["nan"] and r["tau_ratio"] <= 1.0


def test_start_outside_a_limit_is_feasible_and_comes_back(arm):
    plant = DartPlant(arm, with_object=False)
    q0 = HOME.copy()
    q0[3] = arm.lower[3] + math.radians(10)
    plant.reset(q0)
    plant.inject(FaultSet.parse("offset:4@45"))  # the encoder now reads 35° past the lower limit
    m = plant.step()
    assert m.q[3] < arm.lower[3] - math.radians(30)
    controller = QPController(
        arm, stall_detection=False, estimator=None
    )  # plans with the encoder as it reads
    worst = m.q[3]
    target = q0.copy()
    target[3] = arm.lower[3] - 1.0  # even asked to go further out
    for _ in range(200):
        r = controller.solve(m, target)
        assert r.status == "ok"
        plant.apply(r.command)
        m = plant.step()
        assert m.q[3] >= worst - 1e-4  # never further out
        worst = min(worst, m.q[3])
    target[3] = arm.lower[3] + 0.2  # asked to come in: it does
    for _ in range(300):
        r = controller.solve(m, target)
        plant.apply(r.command)
        m = plant.step()
    assert m.q[3] >= arm.lower[3]


def test_a_link_the_encoder_shows_past_its_limit_stays_inside_it(arm):
    """With the estimator the QP plans with the physical angle: the link never passes its stop."""
    plant = DartPlant(arm, with_object=False)
    q0 = HOME.copy()
    q0[3] = arm.lower[3] + math.radians(10)
    plant.reset(q0)
    plant.inject(FaultSet.parse("offset:4@45"))
    m = plant.step()
    controller = QPController(arm)
    target = q0.copy()
    target[3] = arm.lower[3] - 1.0  # asked to go far out
    lowest = np.inf
    for _ in range(400):
        r = controller.solve(m, target)
        assert r.status == "ok"
        plant.apply(r.command)
        m = plant.step()
        lowest = min(lowest, plant.link_positions[3])
    assert lowest >= arm.lower[3] - 1e-3
    assert controller.belief.offset_rad[3] == pytest.approx(math.radians(45), abs=math.radians(0.5))


def test_forced_infeasible_problem_brakes(arm):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    # a speed no torque within limits can bring under the velocity limit in one period
    dq = np.zeros(8)
    dq[0] = 40.0
    fast = Measurement(t=m.t, q=m.q, dq=dq, ee_pose=m.ee_pose)
    controller = QPController(arm)
    r = controller.solve(fast, HOME + 0.3)
    assert r.fallback and r.status == "brake"
    assert np.all(np.isfinite(r.command.tau)) and np.all(np.abs(r.command.tau) <= arm.effort_limit)
    assert r.command.tau[0] < 0  # it decelerates the fast joint
    np.testing.assert_array_equal(r.command.dq_des, 0.0)


def test_stall_detector_finds_an_unannounced_frozen_joint(arm):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    plant.inject(FaultSet.parse("frozen:3"))
    controller = QPController(arm)
    target = HOME.copy()
    target[2] += 0.5
    found_at = None
    for k in range(100):
        r = controller.solve(m, target)
        if r.frozen[2] and found_at is None:
            found_at = k
        plant.apply(r.command)
        m = plant.step()
    assert found_at is not None and found_at * plant.dt <= 0.1
    assert not r.frozen[[0, 1, 3, 4, 5, 6]].any()
    assert r.qdd[2] == 0.0


def test_declared_frozen_joint_gets_zero_acceleration(arm):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(arm, frozen_joints=[2, 6])
    r = controller.solve(m, HOME + 0.4)
    assert r.qdd[1] == 0.0 and r.qdd[5] == 0.0 and np.abs(r.qdd).max() > 1.0


def test_mismatch_monitor_flags_a_hidden_offset(arm):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(arm, estimator=None)  # the monitor alone
    for _ in range(20):
        r = controller.solve(m, HOME)
        assert not r.hidden_fault
        plant.apply(r.command)
        m = plant.step()
    plant.inject(FaultSet.parse("offset:2@30"))
    for _ in range(20):  # the camera's next frame arrives one frame late: within 0.1 s
        r = controller.solve(m, HOME)
        plant.apply(r.command)
        m = plant.step()
    assert r.hidden_fault and r.residual > 0.05


@pytest.mark.parametrize("solver", ["osqp", "quadprog", "proxqp"])
def test_backends_agree_with_daqp(arm, solver):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    target = HOME.copy()
    target[[0, 3, 5]] = arm.upper[[0, 3, 5]] + 1.0  # yaw and rolls onto velocity and position bounds
    reference = QPController(arm, solver="daqp", stall_detection=False)
    other = QPController(arm, solver=solver, stall_detection=False)
    for _ in range(30):
        a, b = reference.solve(m, target), other.solve(m, target)
        assert a.status == b.status == "ok"
        np.testing.assert_allclose(b.qdd, a.qdd, atol=5e-3 * (1 + np.abs(a.qdd).max()))
        plant.apply(a.command)
        m = plant.step()
    assert reference.last_result.active_constraints  # the comparison did involve bounds
    if solver == "osqp":  # one OSQP problem, set up once and updated every step since
        assert other.qp.osqp.setups[arm.nq] == 1


def test_bad_target(arm):
    controller = QPController(arm)
    m = DartPlant(arm, with_object=False).reset()
    with pytest.raises(ValueError, match="q_target contains NaN"):
        controller.solve(m, np.full(8, np.nan))
    with pytest.raises(ValueError, match="not installed"):
        QPController(arm, solver="gurobi")


def test_non_finite_measurement_holds_and_leaves_the_evidence_untouched(arm):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(arm)
    for _ in range(20):
        seen = m
        r = controller.solve(m, HOME + 0.1)
        plant.apply(r.command)
        m = plant.step()
    evidence = controller.estimator.frozen.log_odds.copy(), controller.estimator.frozen._count
    for bad in ({"dq": np.full(8, np.inf)}, {"q": np.full(8, np.nan)}):
        fields = {"t": m.t, "q": m.q, "dq": m.dq, "ee_pose": m.ee_pose, **bad}
        r = controller.solve(Measurement(**fields), HOME + 0.1)
        assert r.status == "bad_measurement" and r.fallback
        assert np.isfinite(r.command.tau).all() and np.abs(r.command.tau).max() <= arm.effort_limit.max()
        np.testing.assert_allclose(r.command.q_des, seen.q)  # hold where the arm was last seen
    assert np.array_equal(controller.estimator.frozen.log_odds, evidence[0])
    assert controller.estimator.frozen._count == evidence[1]
    assert controller.solve(m, HOME + 0.1).status == "ok"  # and goes on with the next good one


@pytest.mark.parametrize("estimator", ["default", None])
def test_an_unreadable_camera_frame_is_no_evidence_of_health(arm, estimator):
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(arm, estimator=estimator)
    for _ in range(40):  # until the camera's frames have shown the model right
        r = controller.solve(m, HOME)
        plant.apply(r.command)
        m = plant.step()
    assert not r.hidden_fault
    blind_pose = (np.full(3, np.nan), m.ee_pose[1])
    r = controller.solve(Measurement(t=m.t + plant.dt, q=m.q, dq=m.dq, ee_pose=blind_pose), HOME)
    assert r.status == "ok" and r.hidden_fault  # wider margins, lower speed


@pytest.mark.parametrize(
    "setting, value",
    [
        ("kp", float("nan")),
        ("kp", -1.0),
        ("kd", -2.0),
        ("a_brake", 0.0),
        ("speed_scale", 1.5),
        ("margin", float("inf")),
        ("imprecise_acceleration", -1.0),
        ("setpoint_feedforward", "inertial"),
    ],
)
def test_bad_settings_are_refused_at_construction(arm, setting, value):
    with pytest.raises(ValueError, match=setting):
        QPController(arm, **{setting: value})


def _hold_against_a_load(arm, observer_hz: float, load: float = 0.2, seconds: float = 1.5) -> float:
    """Hold HOME while an unmodelled 0.2 N·m acts on joint 7; the final error there (rad)."""
    from bpm_control.sim import Command

    plant = DartPlant(arm, with_object=False)
    plant.reset()
    controller = QPController(
        arm, dt=plant.dt, estimator=None, mismatch_monitor=False, disturbance_observer_hz=observer_hz
    )
    m = plant.step()
    for _ in range(int(seconds / plant.dt)):
        c = controller.solve(m, HOME).command
        tau = c.tau.copy()
        tau[6] += load  # a contact couple the model does not know
        plant.apply(Command(q_des=c.q_des, dq_des=c.dq_des, tau=tau))
        m = plant.step()
    return abs(float(plant.link_positions[6] - HOME[6]))


def test_the_disturbance_observer_holds_the_light_wrist_against_an_unmodelled_load(arm):
    without, with_observer = _hold_against_a_load(arm, 0.0), _hold_against_a_load(arm, 10.0)
    assert without > 0.03  # computed torque alone: as stiff as Kp × the wrist's (link + rotor) inertia
    assert with_observer < 0.1 * without


def test_pairs_inside_the_widened_margin_stop_and_below_the_base_margin_doubtful_or_deep_ones_separate():
    from bpm_control.controllers.margins import damper_rows
    from bpm_control.models.arm import DistanceRows

    J = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    rows = DistanceRows(distance=np.array([0.05, 0.009, 0.0]), jacobian=J, pair_index=np.arange(3))
    dq, dt, tau = np.array([-0.1, -0.1]), 0.005, 0.05
    G, h = damper_rows(rows, dq, np.array([0.08, 0.08, 0.08]), tau, 10.0, dt, 0.02, 0.01)
    # G q̈ ≤ h  ⇔  J (q̇ + q̈ dt) ≥ −h + J q̇ : the least next-step separation speed each pair must have
    least = -(h - J @ dq)
    assert least[0] == 0.0  # inside the widened margin, above the base one: no closer, not pushed
    assert least[1] == pytest.approx((0.01 - 0.009) / tau)  # just below the base margin: a gentle push
    assert least[2] == pytest.approx(0.02)  # in contact: at most the separation speed
    np.testing.assert_allclose(G, -J * dt)
    # a model without doubt (margin not widened) leaves the dampers' millimetre of slack alone, but
    # not a pair deeper than it (in contact here: the leak of a fast arm, fuzzer seed 0 case 8) ...
    _, h_sure = damper_rows(rows, dq, np.full(3, 0.01), tau, 10.0, dt, 0.02, 0.01)
    assert -(h_sure - J @ dq)[1] == pytest.approx(0.0, abs=1e-12)
    assert -(h_sure - J @ dq)[2] == pytest.approx(0.02)
    # ... and a margin widened by half a millimetre asks half the separation speed at most of a pair
    # within the slack
    _, h_half = damper_rows(rows, dq, np.full(3, 0.0105), tau, 10.0, dt, 0.02, 0.01)
    assert -(h_half - J @ dq)[1] == pytest.approx(0.01)


class WrongModel:
    """An estimator whose belief is fixed and wrong (a fit on another branch), for the brake."""

    probe_duration = 0.0

    def __init__(self, offset_rad):
        from bpm_control.estimation.fault_belief import FaultBelief

        self.belief = FaultBelief(offset_rad=np.asarray(offset_rad, float))

    def update(self, measurement, command, frame=None):
        return self.belief

    def reset(self):
        pass

    def declare_frozen(self, joints):
        pass


@pytest.mark.parametrize("stiffness", [0.0, 400.0])
def test_the_brake_holds_the_arm_on_a_wrong_model(monkeypatch, arm, stiffness):
    """The fine-tuning cell offset:2,3,4,6@45 seed 4: the QP stayed infeasible for 0.9 s on a wrong
    fit, the brake (which only damps velocity) let the shoulder sag 1.5 cm into the base. Here the hard
    QP is down and the model is 20° wrong on joints 2 and 3: damping velocity alone, the brake lets the
    arm drift most of a radian in 2 s; pulled back toward where it began, it holds."""
    import bpm_control.controllers.solver as solver_module

    real = solver_module.backend_solve

    def hard_qp_down(name, P, c, *args, **kwargs):
        if len(c) > 2 and P[0, 0] != 1.0:  # the brake QP's Hessian is the identity, the hard QP's is not
            raise RuntimeError("hard QP down (injected)")
        return real(name, P, c, *args, **kwargs)

    monkeypatch.setattr(solver_module, "backend_solve", hard_qp_down)
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(
        arm, dt=plant.dt, estimator=WrongModel([0, 0.35, 0.35, 0, 0, 0, 0]), brake_stiffness=stiffness
    )
    q0, drift = m.q.copy(), 0.0
    for _ in range(400):
        r = controller.solve(m, HOME)
        assert r.fallback
        plant.apply(r.command)
        m = plant.step()
        drift = max(drift, float(np.abs(plant.link_positions - q0).max()))
    if stiffness == 0.0:
        assert drift > 0.6  # the case is not vacuous: velocity damping alone lets the arm go
    else:
        assert drift < 0.5 and np.abs(m.dq).max() < 0.01, (drift, np.abs(m.dq).max())


def test_a_pair_deeper_than_the_dampers_slack_is_asked_back_even_with_a_sure_model():
    """With no doubt (margin = base) a pair 0.5 mm inside the base margin is left alone (the
    dampers' first-order slack), one 5 mm inside must open: the curvature a fast arm leaks each step
    would otherwise creep it to contact (fuzzer seed 0, case 8)."""
    from bpm_control.controllers.margins import damper_rows
    from bpm_control.models.arm import DistanceRows

    row = np.zeros((2, 8))
    row[:, 0] = 0.3  # ḋ = 0.3 m/rad · q̇₁
    rows = DistanceRows(distance=np.array([0.0095, 0.005]), jacobian=row, pair_index=np.array([0, 1]))
    G, h = damper_rows(rows, np.zeros(8), 0.01, 0.05, 10.0, 0.005, 0.02, 0.01)
    # G·q̈ ≤ h with G = −J·dt: h ≤ 0 asks J·v⁺ ≥ −h / 1, i.e. the pair to open
    assert h[0] == 0.0
    assert h[1] < 0.0 and -h[1] == pytest.approx(0.02)  # back toward 9 mm at the separation speed cap


class FixedBelief(WrongModel):
    """An estimator whose belief is given: here, a joint believed imprecise."""

    def __init__(self, belief):
        self.belief = belief


def test_an_imprecise_joint_keeps_its_whole_bound_from_its_stops(arm):
    """A fitted imprecision error is one frame's guess: fuzz seed 0 case 7 had one 8° off with a
    1° std, and the link believed clear of its stop hit it at 1.4 rad/s. Believed imprecise by 20°
    and fitted at 0° while the link sits 10° further on, joint 1 driven at its upper stop keeps
    clear of it."""
    import math

    from bpm_control.estimation.fault_belief import FaultBelief

    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    plant.inject(FaultSet.parse("offset:1@10"))  # the link 10° on from what the encoder reads
    imprecision = np.zeros(7)
    imprecision[0] = math.radians(20.0)
    controller = QPController(
        arm, dt=plant.dt, estimator=FixedBelief(FaultBelief(imprecision_rad=imprecision))
    )
    target = HOME.copy()
    target[0] = arm.upper[0] + 0.5
    highest = -np.inf
    for _ in range(600):
        r = controller.solve(m, target)
        plant.apply(r.command)
        m = plant.step()
        highest = max(highest, plant.link_positions[0])
    assert highest < arm.upper[0] - math.radians(5.0), math.degrees(arm.upper[0] - highest)
