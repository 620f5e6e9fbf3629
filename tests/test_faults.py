"""Fault specs: parsing, sampling and bad input."""

import math

import numpy as np
import pytest

from bpm_control.sim import Fault, FaultSet


def test_parse_examples():
    fs = FaultSet.parse("frozen:2,5+offset:3@30")
    assert [(f.mode, f.joint) for f in fs] == [("frozen", 2), ("offset", 3), ("frozen", 5)]
    assert fs.of_mode("offset")[0].magnitude == pytest.approx(math.radians(30))
    assert fs.of_mode("frozen")[0].magnitude is None
    assert FaultSet.parse("offset:4").faults[0].magnitude == pytest.approx(math.radians(45))
    assert FaultSet.parse("imprecise:1,4@10").faults[1].magnitude == pytest.approx(math.radians(10))
    assert FaultSet.parse("frozen:3@45").faults[0].magnitude == pytest.approx(math.radians(45))
    assert FaultSet.parse("offset:3@-30:t=0.5").faults[0].onset == 0.5
    assert not FaultSet.parse("none")
    assert FaultSet.parse(str(fs)) == fs


def test_sample_is_seeded_and_distinct():
    a = FaultSet.sample("frozen", 4, np.random.default_rng(7))
    b = FaultSet.sample("frozen", 4, np.random.default_rng(7))
    assert a == b and len(set(a.joints)) == 4 and all(1 <= j <= 7 for j in a.joints)
    seen = {tuple(FaultSet.sample("offset", 2, np.random.default_rng(s)).joints) for s in range(50)}
    assert len(seen) > 10


@pytest.mark.parametrize(
    "spec, message",
    [
        ("melted:2", "unknown fault mode 'melted'"),
        ("frozen:0", "joint 0 out of range"),
        ("frozen:9", "joint 9 out of range"),
        ("frozen:8", "joint 8 is the gripper"),
        ("frozen:2,2", "duplicate faulty joint 2"),
        ("frozen:2+offset:2", "duplicate faulty joint 2"),
        ("imprecise:3@0", "imprecision bound must be > 0"),
        ("imprecise:3@-5", "imprecision bound must be > 0"),
        ("offset:3@180", "outside \\(-180°, 180°\\)"),
        ("offset:3@-200", "outside"),
        ("offset:3@", "empty magnitude"),
        ("offset:x", "bad joint 'x'"),
        ("offset:3@nan", "bad magnitude"),
        ("frozen:", "names no joints"),
        ("frozen:3@400", "frozen angle 400.0° of joint 3 outside its limits"),
        ("frozen:5@-151", "outside its limits"),
        ("imprecise:2@1e6", "imprecision bound 1e\\+06° above 45°"),
        ("imprecise:2@46", "above 45°"),
        ("frozen:٣", "non-ASCII"),
        ("offset:3@٣٠", "non-ASCII"),
        ("frozen:2:t=1e9", "later than 3600 s"),
        ("", "empty fault spec"),
        ("   ", "empty fault spec"),
    ],
)
def test_bad_specs(spec, message):
    with pytest.raises(ValueError, match=message):
        FaultSet.parse(spec)


@pytest.mark.parametrize("degree", [0, 8, -1])
def test_bad_degree(degree):
    with pytest.raises(ValueError, match=f"degree must be 1..7, got {degree}"):
        FaultSet.sample("frozen", degree, np.random.default_rng(0))


def test_bad_mode_in_sample():
    with pytest.raises(ValueError, match="unknown fault mode 'stuck'"):
        FaultSet.sample("stuck", 1, np.random.default_rng(0))


def test_parse_and_inject_accept_the_same_set(arm):
    """What parses injects: every set `FaultSet.parse` accepts, a plant accepts too."""
    from bpm_control.sim import DartPlant

    plant = DartPlant(arm, with_object=False)
    for spec in ("frozen:3@170", "frozen:4@-150", "imprecise:2@45", "offset:1@-179", "frozen:2:t=3600"):
        plant.reset()
        plant.inject(FaultSet.parse(spec))
    assert Fault("frozen", 3, math.radians(175)).magnitude == pytest.approx(math.radians(175))


def test_explicit_sets_up_to_seven():
    assert len(FaultSet.parse("frozen:1,2,3,4,5,6,7")) == 7
    with pytest.raises(ValueError, match="onset"):
        Fault("frozen", 2, None, onset=-1.0)


def test_offset_vector_holds_each_offset_at_its_joint_and_nothing_else():
    faults = FaultSet.parse("offset:2@30+frozen:4+imprecise:6@10+offset:7@-45")
    v = faults.offset_vector(8)
    assert v.shape == (8,)
    np.testing.assert_allclose(np.degrees(v), [0, 30, 0, 0, 0, 0, -45, 0], atol=1e-12)
