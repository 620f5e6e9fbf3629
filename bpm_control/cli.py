"""The `bpm-control` command line."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from bpm_control.campaign.methods import CAMPAIGN_METHODS, DEFAULT_PRIOR_STEPS, METHOD_NAMES
from bpm_control.cli_types import (
    MAX_SEEDS,
    Parser,
    count,
    degrees,
    fault_list,
    fault_spec,
    joints,
    mode_list,
    seconds,
    seed,
)
from bpm_control.learning.common.seeds import SPLITS

TORCH_THREADS = 1  # one core per process: campaign workers run side by side
LOG_LEVELS = ("debug", "info", "warning", "error")
SEED_HELP = "seed of every random draw (the same seed gives the same numbers)"
JSON_HELP = "print the result as JSON"
TENSORBOARD_HELP = "also write each episode's numbers as TensorBoard scalars to this directory"


def _demo(args: argparse.Namespace) -> int:
    if args.plant == "dynamixel":
        if not args.port:
            raise ValueError("--plant dynamixel needs --port (e.g. /dev/ttyUSB0)")
        _limit_torch_threads()
        from bpm_control.demo import hardware_reach

        result = hardware_reach(args.port, seed=args.seed, config=args.config)
        verdict = "reached" if result["success"] else "MISSED"
        print(
            json.dumps(result)
            if args.json
            else f"reach on {args.port}: {verdict}, final error {100 * result['error_m']:.1f} cm "
            f"(hand from {result['hand_pose_source']}); servo errors {result['servo_errors'] or 'none'}"
        )
        if not result["success"]:
            print(
                f"bpm-control: error: the hand ended {100 * result['error_m']:.1f} cm from the target",
                file=sys.stderr,
            )
            return 1
        return 0
    from pathlib import Path

    from bpm_control.campaign import check_writable

    check_writable(Path(args.out))  # before the work, not after it
    _limit_torch_threads()
    from bpm_control.demo import bpm_demo, print_demo

    report = bpm_demo(
        fault=args.fault,
        episodes=args.episodes,
        eval_episodes=args.eval_episodes,
        seed=args.seed,
        out=args.out,
        progress=not args.json,
    )
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        print_demo(report)
    if args.view:  # the same fault and seed in the browser, and an animation next to demo.json
        from bpm_control.viewer import view_repair

        shown = view_repair(
            report["faults"],
            seed=args.seed,
            episodes=args.episodes,
            html=Path(args.out) / "replay.html",
            progress=not args.json,
        )
        if not args.json:
            print(f"  viewer {shown['url']}; animation {shown['html']}")
    return 0


def _view(args: argparse.Namespace) -> int:
    if args.html is not None:
        from bpm_control.campaign import check_writable

        check_writable(Path(args.html).resolve().parent, "--html")
    _limit_torch_threads()
    from bpm_control.viewer import view_repair

    result = view_repair(
        args.fault,
        seed=args.seed,
        episodes=args.episodes,
        html=args.html,
        hold=args.hold,
        progress=not args.json,
    )
    print(
        json.dumps(result)
        if args.json
        else f"{result['faults']}: π0 {'reached' if result['before_success'] else 'missed'}, after BPM "
        f"{'reached' if result['after_success'] else 'missed'}"
        + (f"; animation {result['html']}" if "html" in result else "")
    )
    return 0


def _hardware(args: argparse.Namespace) -> int:
    from bpm_control.hardware import tools

    if args.action == "calibrate":
        if not args.out:
            raise ValueError("hardware calibrate needs --out FILE (a calibrated copy of the configuration)")
        result = tools.calibrate(args.port, args.out, args.config)
    else:
        result = getattr(tools, args.action)(args.port, args.config)
    if args.json:
        print(json.dumps(result, indent=1))
    elif args.action == "scan":
        for r in result["servos"]:
            print(f"joint {r['joint']} id {r['id']} {r['model']}: {'ok' if r['ok'] else r['problem']}")
        print(
            f"latency timer: "
            f"{result['latency_timer_ms'] if result['latency_timer_ms'] is not None else 'n/a'} ms"
        )
    elif args.action == "read":
        for j in result["joints"]:
            value = f"{j['opening_mm']:.1f} mm" if "opening_mm" in j else f"{j['angle_deg']:.2f}°"
            print(f"joint {j['joint']} (id {j['id']}): {value}, torque {'on' if j['torque_on'] else 'off'}")
    else:
        print(
            f"zero offsets written to {result['out']}: "
            + ", ".join(f"{j}: {v:.2f}°" for j, v in result["zero_offset_deg"].items())
        )
    return 0 if args.action != "scan" or result["ok"] else 1


def _bench(args: argparse.Namespace) -> int:
    from bpm_control.bench import run_all

    report = run_all(steps=args.steps)
    text = json.dumps(report, indent=2)
    print(text if args.json else _summary(report))
    return 0


def _summary(report: dict) -> str:
    lines = [
        f"DART step {report['dart_step']['median_us']:.0f} µs "
        f"(RTF {report['dart_step']['real_time_factor']:.0f}x)",
        f"policy step (50 ms) {report['policy_step_50ms']['median_us'] / 1000:.2f} ms",
    ]
    for solver, r in report["controller"].items():
        lines.append(
            f"controller[{solver}] median {r['step']['median_us']:.0f} µs, p99 {r['step']['p99_us']:.0f} µs "
            f"(estimator {r['estimator']['median_us']:.0f} µs)"
        )
    blind = report["controller_blind"]["step"]
    lines.append(
        f"controller blind (no estimator) median {blind['median_us']:.0f} µs, p99 {blind['p99_us']:.0f} µs"
    )
    for spec, r in report["controller_under_fault"].items():
        lines.append(
            f"controller under {spec} median {r['step']['median_us']:.0f} µs, "
            f"p99 {r['step']['p99_us']:.0f} µs"
        )
    lines.append(f"reach env {report['reach_env']['policy_steps_per_s']:.0f} policy steps/s")
    if "against_pink_interleaved" in report:
        r = report["against_pink_interleaved"]
        lines.append(
            f"interleaved on the same targets: ours {r['ours']['median_us']:.0f} µs, pink solve_ik "
            f"{r['pink_solve_ik']['median_us']:.0f} µs (ratio {r['ours_over_pink_median']:.3f})"
        )
    p = report["provenance"]
    lines.append(
        f"commit {(p['commit'] or 'unknown')[:12]}{' (dirty)' if p['dirty'] else ''}, "
        f"{p['cpu_model']}, {p['cpu_cores']} cores"
    )
    return "\n".join(lines)


def _pretrain(args: argparse.Namespace) -> int:
    import time
    from pathlib import Path

    from bpm_control.campaign import check_writable

    check_writable(Path(args.out).parent)  # before the work, not after it
    if args.init is not None and not Path(args.init).is_file():
        raise ValueError(f"--init {args.init!r}: no such policy file")
    _limit_torch_threads()
    from bpm_control.learning.common.scalars import Scalars
    from bpm_control.learning.ddpg.pretraining import pretrain

    t = time.perf_counter()
    with Scalars(args.tensorboard) as scalars:
        agent = pretrain(
            args.out,
            args.steps,
            seed=args.seed,
            checkpoint_every=args.checkpoint_every,
            faults=args.faults,
            init=args.init,
            force_new=args.force_new,
            scalars=scalars,
        )
    recent = agent.state.episodes[-100:]
    summary = {
        "out": str(args.out),
        "steps": agent.state.steps,
        "episodes": len(agent.state.episodes),
        "ensemble_members": len(agent.state.ensemble),
        "wall_s": time.perf_counter() - t,
        "recent_success_rate": float(np.mean([e["success"] for e in recent])) if recent else 0.0,
    }
    print(json.dumps(summary) if args.json else "\n".join(f"{k}: {v}" for k, v in summary.items()))
    return 0


def _adapt(args: argparse.Namespace) -> int:
    from bpm_control.campaign.methods import METHODS

    method = METHODS[args.method]
    # the settings checked before the learning stack (torch, DART) is imported: a bad one costs nothing
    if method.uses_library and not args.library:
        raise ValueError(f"--method {args.method} needs --library DIR (made by `bpm-control priors`)")
    if args.save_policy is not None and not method.learns_ddpg:
        raise ValueError(f"--save-policy: method {args.method!r} has no DDPG policy to save")
    _limit_torch_threads()
    from bpm_control.campaign.run import run_adaptation
    from bpm_control.learning.bpm.library import PriorLibrary
    from bpm_control.learning.common.scalars import Scalars
    from bpm_control.models import FaultSet

    library = None
    if method.uses_library:
        library = PriorLibrary(args.library)
        if not len(library):
            raise ValueError(
                f"--library {args.library!r} holds no priors (make them with `bpm-control priors`)"
            )
    if args.save_policy is not None:
        from bpm_control.campaign import check_writable

        check_writable(Path(args.save_policy).resolve().parent)
    with Scalars(args.tensorboard) as scalars:
        run = run_adaptation(
            args.method,
            FaultSet.parse(args.fault),
            args.episodes,
            seed=args.seed,
            eval_episodes=args.eval_episodes,
            progress=not args.json,
            library=library,
            leave_out=not args.no_leave_out,
            save_policy=args.save_policy,
            scalars=scalars,
        )
    if args.json:
        print(json.dumps(run))
    else:
        curve = " ".join("S" if e["success"] else "." for e in run["episodes"])
        print(f"{run['method']} on {run['faults']} (seed {run['seed']}): episodes {curve}")
        after = ", ".join(f"{v:.0%} after {k} episodes" for k, v in run["eval_after"].items())
        first = run["episodes_to_success"]
        print(
            f"first success in episode {first}" if first is not None else "no successful episode",
            f"; evaluation success on fresh targets: {after}; "
            f"median final error {100 * run['eval_median_position_error_m']:.1f} cm",
            sep="",
        )
        if "bpm" in run:
            print(
                f"accept rate per episode: {' '.join(f'{a:.2f}' for a in run['bpm']['accept_rate'])}; "
                f"learner restarted from {run['bpm']['learner_prior']}"
            )
    return 0


def _priors(args: argparse.Namespace) -> int:
    _limit_torch_threads()
    from bpm_control.campaign.library import add_run_prior, build_library
    from bpm_control.learning.bpm.library import single_joint_faults

    if args.from_run is not None:
        if not args.faults or len(args.faults) != 1:
            raise ValueError("--from-run needs --faults with the one fault spec the run adapted to")
        entry = add_run_prior(args.out, args.from_run, args.faults[0])
        print(
            json.dumps({"added": entry.name, "faults": entry.faults}) if args.json else f"added {entry.name}"
        )
        return 0
    faults = args.faults or single_joint_faults(args.modes, args.joints)
    library = build_library(
        args.out, faults, steps=args.steps, seed=args.seed, workers=args.workers, progress=not args.json
    )
    built = [library.entries[e].__dict__ for e in sorted(library.entries)]
    summary = {"out": args.out, "priors": len(built), "pretraining_s": sum(e["wall_s"] for e in built)}
    print(
        json.dumps({**summary, "index": built})
        if args.json
        else "\n".join(f"{k}: {v}" for k, v in summary.items())
    )
    return 0


def _campaign_library(args: argparse.Namespace, modes: list[str], methods: list[str], library_dir: str):
    """The prior library's record for the report, built (or resumed) when a method needs it."""
    from bpm_control.campaign.methods import LIBRARY_METHODS

    if not any(m in LIBRARY_METHODS for m in methods):
        return None
    from bpm_control.campaign.library import build_library
    from bpm_control.learning.bpm.library import single_joint_faults

    built = build_library(
        library_dir,
        single_joint_faults(modes, list(range(1, 8))),
        steps=args.prior_steps,
        workers=args.workers,
        progress=not args.json,
    )
    return {
        "directory": library_dir,
        "priors": len(built),
        "prior_steps": args.prior_steps,
        "leave_out": not args.no_leave_out,
        "pretraining_s": sum(e.wall_s for e in built.entries.values()),
    }


def _evaluate(args: argparse.Namespace) -> int:
    _limit_torch_threads()
    import time
    from pathlib import Path

    from bpm_control.campaign import check_writable, plan, run_campaign, spec_config
    from bpm_control.campaign.campaign import check_resume
    from bpm_control.campaign.claims import claims_table
    from bpm_control.campaign.figures import write_figures
    from bpm_control.campaign.report import load_report
    from bpm_control.learning.common.files import atomic_write

    modes = [m.strip() for m in args.modes.split(",") if m.strip()]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    degrees = args.degrees
    out = Path(args.out)
    library_dir = str(Path(args.library) if args.library else out / "library")
    specs = plan(
        modes,
        degrees,
        args.seeds,
        methods,
        args.episodes,
        args.eval_episodes,
        library_dir,
        not args.no_leave_out,
        args.split,
    )  # validates first
    check_writable(out)
    if not args.force_new:  # a report this command cannot resume is refused before minutes of pretraining
        check_resume(
            load_report(out / "report.json"),
            spec_config(
                modes, degrees, args.seeds, methods, args.episodes, args.eval_episodes, split=args.split
            ),
        )
    t = time.perf_counter()
    library = _campaign_library(args, modes, methods, library_dir)
    config = spec_config(
        modes, degrees, args.seeds, methods, args.episodes, args.eval_episodes, library, args.split
    )
    report = run_campaign(
        out,
        specs,
        config,
        workers=args.workers,
        executor=args.executor,
        address=args.address,
        progress=not args.json,
        force_new=args.force_new,
        allow_mixed=args.allow_mixed,
    )
    figures = write_figures(report, out)
    claims = claims_table(report)
    atomic_write(out / "claims.md", lambda f: f.write(claims.encode()))
    summary = {
        "out": str(out),
        "runs": len(report["runs"]),
        "wall_s": time.perf_counter() - t,
        "figures": [str(p) for p in figures],
        "summary": report["summary"],
    }
    print(json.dumps(summary, indent=1) if args.json else claims)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from bpm_control import __version__

    parser = Parser(prog="bpm-control", description=__doc__)
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    parser.add_argument(
        "--log-level",
        choices=LOG_LEVELS,
        default="warning",
        help="what the driver, campaign, estimator and learners log to stderr",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)

    demo = sub.add_parser("demo", help="a sudden fault, π0 before, BPM adapting, after, and a grasp (DART)")
    demo.add_argument(
        "--fault",
        type=fault_spec,
        default=None,
        help="fault spec, e.g. 'frozen:2' or 'offset:3@45' (default: a single-joint fault on which π0 fails)",
    )
    demo.add_argument("--episodes", type=count(0), default=10, help="BPM adaptation episodes")
    demo.add_argument("--eval-episodes", type=count(1), default=10, help="fresh targets before and after")
    demo.add_argument("--seed", type=seed, default=0, help=SEED_HELP)
    demo.add_argument("--out", default="bpm_demo", help="where demo.json and demo.png go")
    demo.add_argument(
        "--plant", choices=["dart", "dynamixel"], default="dart", help="DART, or π0's reach on a real bus"
    )
    demo.add_argument(
        "--port", default=None, help="serial port of the Dynamixel bus (with --plant dynamixel)"
    )
    demo.add_argument("--config", default=None, help="bus configuration TOML (with --plant dynamixel)")
    demo.add_argument("--view", action="store_true", help="then show before / after in the browser (meshcat)")
    demo.add_argument("--json", action="store_true", help=JSON_HELP)
    demo.set_defaults(func=_demo)

    pre = sub.add_parser("pretrain", help="train the healthy-arm reach policy π0 with DDPG (resumable)")
    pre.add_argument("--steps", type=count(1), required=True, help="env steps in all")
    pre.add_argument("--seed", type=seed, default=0, help=SEED_HELP)
    pre.add_argument("--out", required=True, help="policy file; the training checkpoint sits next to it")
    pre.add_argument("--checkpoint-every", type=count(1), default=25, help="episodes between checkpoints")
    pre.add_argument(
        "--faults", type=fault_spec, default=None, help="train on a faulted arm (a prior for BPM's library)"
    )
    pre.add_argument("--init", default=None, help="start from this policy file (e.g. π0) instead of scratch")
    pre.add_argument(
        "--force-new",
        action="store_true",
        help="discard a checkpoint made with other settings and start over",
    )
    pre.add_argument("--tensorboard", default=None, metavar="DIR", help=TENSORBOARD_HELP)
    pre.add_argument("--json", action="store_true", help=JSON_HELP)
    pre.set_defaults(func=_pretrain)

    adapt = sub.add_parser(
        "adapt", help="adapt a method to a fault for N episodes, then evaluate on fresh targets"
    )
    adapt.add_argument(
        "--fault", type=fault_spec, required=True, help="fault spec, e.g. frozen:2 or offset:3@45"
    )
    adapt.add_argument("--method", required=True, choices=METHOD_NAMES, help="the adaptation method")
    adapt.add_argument("--episodes", type=count(0), default=20, help="adaptation episodes")
    adapt.add_argument(
        "--eval-episodes", type=count(1), default=20, help="fresh targets per evaluation (after 5, 10, N)"
    )
    adapt.add_argument("--seed", type=seed, default=0, help=SEED_HELP)
    adapt.add_argument(
        "--library", default=None, help="the prior library (bpm, bpm-nofilter, ddpg-finetune-library)"
    )
    adapt.add_argument(
        "--no-leave-out",
        action="store_true",
        help="keep priors trained on this very fault (by default they are left out)",
    )
    adapt.add_argument(
        "--save-policy", default=None, help="write the adapted policy here (for `priors --from-run`)"
    )
    adapt.add_argument("--tensorboard", default=None, metavar="DIR", help=TENSORBOARD_HELP)
    adapt.add_argument("--json", action="store_true", help="print the run object (as report.json holds it)")
    adapt.set_defaults(func=_adapt)

    ev = sub.add_parser(
        "evaluate", help="the fault campaign: methods × modes × degrees × seeds → report.json + figures"
    )
    ev.add_argument("--modes", default="frozen,offset,imprecise", help="comma-separated fault modes")
    ev.add_argument(
        "--degrees", type=degrees, default=[1, 2, 3, 4], help="faulty joints per run, e.g. 1-4 or 1,2"
    )
    ev.add_argument("--seeds", type=count(1, MAX_SEEDS), default=3, help="seeds per (mode, degree) cell")
    ev.add_argument(
        "--split",
        choices=list(SPLITS),
        default="dev",
        help="the run seeds: dev (for choosing settings) or test (the shipped campaign's, disjoint)",
    )
    ev.add_argument(
        "--methods",
        default=",".join(CAMPAIGN_METHODS),
        help=f"comma-separated, from {', '.join(METHOD_NAMES)}",
    )
    ev.add_argument("--episodes", type=count(0), default=20, help="adaptation episodes per run")
    ev.add_argument("--eval-episodes", type=count(1), default=20, help="fresh targets per final evaluation")
    ev.add_argument("--out", required=True, help="the campaign directory (report.json, figures, claims.md)")
    ev.add_argument("--workers", type=count(1), default=None, help="worker processes (default: cores)")
    ev.add_argument(
        "--executor", choices=["process", "ray"], default="process", help="local processes, or a Ray cluster"
    )
    ev.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    ev.add_argument(
        "--library", default=None, help="the prior library (default: OUT/library, built on first use)"
    )
    ev.add_argument(
        "--prior-steps", type=count(1), default=DEFAULT_PRIOR_STEPS, help="env steps per library prior"
    )
    ev.add_argument(
        "--no-leave-out", action="store_true", help="let runs see priors trained on their own fault"
    )
    ev.add_argument(
        "--force-new", action="store_true", help="start over although OUT/report.json has other settings"
    )
    ev.add_argument(
        "--allow-mixed",
        action="store_true",
        help="resume although OUT/report.json holds runs of another commit (claims.md lists them)",
    )
    ev.add_argument("--json", action="store_true", help=JSON_HELP)
    ev.set_defaults(func=_evaluate)

    pri = sub.add_parser(
        "priors", help="the prior library: one DDPG prior per single-joint fault, from π0 (resumable)"
    )
    pri.add_argument(
        "--modes",
        type=mode_list,
        default=["frozen", "offset", "imprecise"],
        help="comma-separated fault modes",
    )
    pri.add_argument(
        "--joints", type=joints, default=list(range(1, 8)), help="one prior per joint: e.g. 1-7 or 2,4"
    )
    pri.add_argument(
        "--faults", type=fault_list, default=None, help="a chosen set instead, e.g. offset:4@45,frozen:3"
    )
    pri.add_argument("--steps", type=count(1), default=DEFAULT_PRIOR_STEPS, help="env steps per prior")
    pri.add_argument("--seed", type=seed, default=0, help=SEED_HELP)
    pri.add_argument("--workers", type=count(1), default=None, help="worker processes (default: cores)")
    pri.add_argument(
        "--from-run", default=None, help="add this adapted policy (adapt --save-policy) as a prior"
    )
    pri.add_argument("--out", required=True, help="the library directory (index.json + one file per prior)")
    pri.add_argument("--json", action="store_true", help=JSON_HELP)
    pri.set_defaults(func=_priors)

    view = sub.add_parser(
        "view",
        help="π0 before and BPM after on one target, in the browser (meshcat) and as an HTML animation",
    )
    view.add_argument(
        "--fault", type=fault_spec, default=None, help="default: a single-joint fault on which π0 fails"
    )
    view.add_argument("--episodes", type=count(0), default=10, help="BPM adaptation episodes")
    view.add_argument("--seed", type=seed, default=0, help=SEED_HELP)
    view.add_argument(
        "--html", default=None, help="also write a standalone animation here (e.g. replay.html)"
    )
    view.add_argument(
        "--hold", type=seconds, default=0.0, help="keep replaying in the browser for this many seconds"
    )
    view.add_argument("--json", action="store_true", help=JSON_HELP)
    view.set_defaults(func=_view)

    hw = sub.add_parser(
        "hardware", help="the real bus: scan (ping, model check), read (encoders), calibrate (zero offsets)"
    )
    hw.add_argument(
        "action",
        choices=["scan", "read", "calibrate"],
        help="scan: ping and check models; read: encoder angles; calibrate: zero offsets",
    )
    hw.add_argument("--port", required=True, help="serial port, e.g. /dev/ttyUSB0")
    hw.add_argument("--config", default=None, help="bus configuration TOML (default: the paper's arm)")
    hw.add_argument(
        "--out", default=None, help="calibrate: where the calibrated copy of the configuration goes"
    )
    hw.add_argument("--json", action="store_true", help=JSON_HELP)
    hw.set_defaults(func=_hardware)

    bench = sub.add_parser(
        "bench", help="timings of DART, Pinocchio, the QP step per backend, and pink (peer)"
    )
    bench.add_argument("--steps", type=count(10), default=2000, help="controller steps per timing")
    bench.add_argument("--json", action="store_true", help=JSON_HELP)
    bench.set_defaults(func=_bench)
    return parser


def _limit_torch_threads() -> None:
    """Library code never sets torch's thread count; the command line does, for its own process,
    once a command's settings are checked (importing torch takes a second)."""
    import torch

    torch.set_num_threads(TORCH_THREADS)


LONG_WORK = ("pretrain", "priors", "evaluate")  # a stop signal ends them with what finished recorded


def main(argv: list[str] | None = None) -> int:
    from bpm_control.learning.common.interrupts import Interrupted, stop_requests

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # a bad argument (status 2) or --help (0): already printed
        return int(exc.code or 0)
    logging.basicConfig(
        level=getattr(logging, args.log_level.upper()),
        format="%(asctime)s %(name)s %(levelname)s: %(message)s",
    )
    try:
        if args.command in LONG_WORK:  # pretraining stops between episodes; pools at once
            with stop_requests(raise_at_once=args.command != "pretrain"):
                return args.func(args)
        return args.func(args)
    except Interrupted as stop:
        kept = stop.progress or "nothing had finished"
        print(f"interrupted: {kept}; rerun the same command to resume", file=sys.stderr)
        return stop.exit_code
    except ValueError as exc:
        print(f"bpm-control: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # ENOSPC, EISDIR, EACCES on an output: the previous files are intact
        where = exc.filename2 or exc.filename  # os.replace(tmp, path): the path is the second name
        print(
            f"bpm-control: error: {str(where) + ': ' if where else ''}{exc.strerror or exc}", file=sys.stderr
        )
        return 1
    except RuntimeError as exc:  # a BusError (the bus failed, the safe state was tried), a SolverFailure
        print(f"bpm-control: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
