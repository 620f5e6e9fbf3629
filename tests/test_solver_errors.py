"""A failing QP backend is visible: never read as infeasibility, counted, refused where it cannot work."""

import numpy as np
import pytest

import bpm_control.controllers.solver as solver_module
from bpm_control.campaign.claims import claims_table
from bpm_control.campaign.report import make_report
from bpm_control.cli import main
from bpm_control.controllers import QPController
from bpm_control.controllers.solver import SolverFailure
from bpm_control.models import HOME, FaultSet
from bpm_control.sim import DartPlant

real_backend = solver_module.backend_solve


def broken_backend(every: int = 1):
    """A backend that solves the 2×2 probe but raises on every `every`-th larger problem."""
    calls = {"n": 0}

    def backend_solve(name, P, q, *args, **kwargs):
        if len(q) <= 2:
            return real_backend(name, P, q, *args, **kwargs)
        calls["n"] += 1
        if calls["n"] % every == 0:
            raise RuntimeError("backend crashed (injected)")
        return real_backend(name, P, q, *args, **kwargs)

    return backend_solve


def test_a_raising_backend_is_a_solver_error_and_the_arm_still_brakes(monkeypatch, arm):
    monkeypatch.setattr(solver_module, "backend_solve", broken_backend())
    plant = DartPlant(arm, with_object=False)
    m = plant.reset()
    controller = QPController(arm, dt=plant.dt)
    for _ in range(20):
        r = controller.solve(m, HOME + 0.3)
        plant.apply(r.command)
        m = plant.step()
        assert r.status == "solver_error" and r.fallback
        assert r.solver_error == "RuntimeError: backend crashed (injected)"
    assert np.abs(m.dq).max() < 0.5  # the brake held the arm: it did not run off toward the target
    assert controller.qp.errors >= 20 and controller.qp.first_error.startswith("RuntimeError")


def test_a_backend_that_cannot_solve_the_probe_is_refused_at_construction(monkeypatch, arm):
    def always_raises(*args, **kwargs):
        raise ImportError("libdaqp.so: cannot open shared object file")

    monkeypatch.setattr(solver_module, "backend_solve", always_raises)
    with pytest.raises(
        ValueError, match=r"QP solver 'daqp' cannot solve a 2×2 test QP: ImportError: libdaqp"
    ):
        QPController(arm)


def test_solver_errors_are_counted_in_the_run_record_and_left_out_of_the_claims(monkeypatch):
    from bpm_control.campaign.run import run_adaptation

    monkeypatch.setattr(solver_module, "backend_solve", broken_backend(every=3))
    run = run_adaptation("pi0", FaultSet.parse("frozen:4"), 0, seed=0, eval_episodes=1, progress=False)
    counts = run["controller"]
    assert 0 < counts["solver_errors"] < counts["steps"]  # the hard QP raised; the recovery QP solved
    assert counts["first_solver_error"] == "RuntimeError: backend crashed (injected)"
    run["mode"], run["degree"] = "frozen", 1
    clean = {**run, "seed": 1, "controller": {**counts, "solver_errors": 0}}
    report = make_report({"methods": ["pi0"], "episodes": 0}, [run, clean])
    assert report["controller"]["solver_errors"] == counts["solver_errors"]
    assert report["controller"]["runs_with_solver_errors"] == 1
    table = claims_table(report)
    assert "Left out of every number above, for QP solver errors: pi0 frozen d1 s0" in table


def test_adapt_fails_with_one_line_when_every_solve_fails(monkeypatch, capsys):
    from bpm_control.campaign.run import run_adaptation

    monkeypatch.setattr(solver_module, "backend_solve", broken_backend())
    with pytest.raises(SolverFailure, match="every QP solve of the run failed"):
        run_adaptation("pi0", FaultSet.parse("frozen:4"), 0, eval_episodes=1, progress=False)
    code = main(
        [
            "adapt",
            "--fault",
            "frozen:4",
            "--method",
            "pi0",
            "--episodes",
            "0",
            "--eval-episodes",
            "1",
            "--json",
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1
    assert err[0].startswith("bpm-control: error: every QP solve of the run failed") and "injected" in err[0]
