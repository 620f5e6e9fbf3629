"""Bad command-line input: one `bpm-control: error:` line naming the option and value, before any work."""

import subprocess
import sys
from pathlib import Path

import pytest

CONSOLE_SCRIPT = Path(sys.executable).with_name("bpm-control")  # what `pip install -e .` put on PATH

CASES = [
    (["pretrain", "--steps", "0", "--out", "{tmp}/p.pt"], "--steps", "0"),
    (["pretrain", "--steps", "-5", "--out", "{tmp}/p.pt"], "--steps", "-5"),
    (
        ["pretrain", "--steps", "10", "--checkpoint-every", "0", "--out", "{tmp}/p.pt"],
        "--checkpoint-every",
        "0",
    ),
    (["pretrain", "--steps", "10", "--seed", str(2**70), "--out", "{tmp}/p.pt"], "--seed", str(2**70)),
    (["pretrain", "--steps", "10", "--out", "/proc/no/p.pt"], "--out", "/proc/no"),
    (["adapt", "--fault", "frozen:2", "--method", "bpm", "--eval-episodes", "0"], "--eval-episodes", "0"),
    (["adapt", "--fault", "", "--method", "bpm"], "--fault", "empty fault spec"),
    (["adapt", "--fault", "frozen:2:t=1e9", "--method", "oracle"], "--fault", "3600"),
    (["adapt", "--fault", "frozen:3@400", "--method", "oracle"], "--fault", "400.0°"),
    (["evaluate", "--seeds", str(10**12), "--out", "{tmp}/c"], "--seeds", str(10**12)),
    (["evaluate", "--degrees", "3-1", "--out", "{tmp}/c"], "--degrees", "3-1"),
    (["evaluate", "--degrees", "0-2", "--out", "{tmp}/c"], "--degrees", "0-2"),
    (["adapt", "--fault", "frozen:2", "--method", "bpm"], "--method bpm", "--library"),
    (
        ["adapt", "--fault", "frozen:2", "--method", "itae", "--save-policy", "{tmp}/p.pt"],
        "--save-policy",
        "itae",
    ),
    (["priors", "--modes", "frozen,melted", "--out", "{tmp}/lib"], "--modes", "melted"),
    (["priors", "--joints", "0-3", "--out", "{tmp}/lib"], "--joints", "joint must be 1..7, got 0"),
    (["view", "--hold", "-5"], "--hold", "-5"),
    (["view", "--hold", "nan"], "--hold", "nan"),
    (["view", "--html", "/proc/no/replay.html"], "--html", "/proc/no"),
    (["priors", "--faults", "offset:9@45", "--out", "{tmp}/lib"], "--faults", "9"),
    (["hardware", "calibrate", "--port", "/dev/null"], "calibrate", "--out"),
    (["demo", "--seed", "-1", "--out", "{tmp}/d"], "--seed", "-1"),
    (["demo", "--out", "/proc/no/demo"], "--out", "/proc/no"),
]


@pytest.mark.parametrize("argv, option, value", CASES, ids=[" ".join(c[0][:3]) for c in CASES])
def test_bad_input_gives_one_error_line(tmp_path, argv, option, value):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert CONSOLE_SCRIPT.is_file(), f"{CONSOLE_SCRIPT} is missing: install the package (README)"
    out = subprocess.run([str(CONSOLE_SCRIPT), *argv], capture_output=True, text=True, timeout=120)
    lines = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2, out.stderr
    assert len(lines) == 1 and lines[0].startswith("bpm-control: error:"), out.stderr
    assert option in lines[0] and value in lines[0], lines[0]
    assert not any(tmp_path.iterdir())  # nothing written


def test_version_prints_the_package_version():
    from importlib.metadata import version

    import bpm_control

    out = subprocess.run([str(CONSOLE_SCRIPT), "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    assert out.stdout.strip() == f"bpm-control {version('bpm-control')}"
    assert version("bpm-control") == bpm_control.__version__


def test_every_flag_of_every_command_has_help_and_shows_its_default():
    import argparse

    from bpm_control.cli import build_parser

    parser = build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    undocumented = [
        (name, action.dest)
        for name, sub in [("bpm-control", parser), *commands.choices.items()]
        for action in sub._actions
        if not action.help and not isinstance(action, argparse._SubParsersAction)
    ]
    assert not undocumented
    assert "(default: 2000)" in commands.choices["bench"].format_help()
    assert "(default: None)" not in commands.choices["adapt"].format_help()


EARLY_REFUSALS = [
    ["adapt", "--fault", "frozen:2", "--method", "bpm"],
    ["adapt", "--fault", "frozen:2", "--method", "itae", "--save-policy", "{tmp}/p.pt"],
    ["pretrain", "--steps", "10", "--out", "/proc/no/p.pt"],
    ["view", "--html", "/proc/no/replay.html"],
    ["demo", "--out", "/proc/no/demo"],
]


@pytest.mark.parametrize("argv", EARLY_REFUSALS, ids=[" ".join(a[:3]) for a in EARLY_REFUSALS])
def test_bad_input_is_refused_before_the_learning_stack_is_imported(tmp_path, argv):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    script = (
        "import sys\nfrom bpm_control.cli import main\n"
        f"code = main({argv!r})\nprint(code, 'torch' in sys.modules, 'dartpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["2", "False", "False"], out.stdout + out.stderr


def test_a_command_that_runs_limits_torch_to_its_threads(tmp_path):
    script = (
        "import torch\nfrom bpm_control.cli import TORCH_THREADS, main\n"
        f"code = main(['pretrain', '--steps', '10', '--out', {str(tmp_path / 'p.pt')!r}, '--json'])\n"
        "print('result', code, torch.get_num_threads(), TORCH_THREADS)"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    last = out.stdout.strip().splitlines()[-1].split()
    assert last[0] == "result" and last[1] == "0" and last[2] == last[3], out.stderr[-500:]
