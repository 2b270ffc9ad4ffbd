"""check_safety_filter: every registered method and the library's other filters pass it, broken ones fail it
with one line that says what broke."""

import numpy as np
import pytest

import formationlab as fl
from formationlab.control.safety import (
    METHODS,
    Guard,
    GuardSettings,
    SafetyCheckError,
    SafetySettings,
    check_safety_filter,
)
from formationlab.control.safety.freeze import SafetyParams
from formationlab.control.swarm.controller import SwarmParams, freeze_filter
from formationlab.core.shapes import Circle


def lf_settings(name, **options):
    """Settings of a leader-follower scenario with 0.5 m vehicles and finite bounds."""
    return SafetySettings(
        name,
        "leader-follower",
        0.1,
        1.0,
        1.5,
        0.2,
        0.5,
        options=options,
        freeze=SafetyParams(vehicle_length=0.5, k_f=0.0),
        release_speed=0.2,
    )


def built(entry, **options):
    if not entry.available():
        pytest.skip(f"{entry.name} needs the [{entry.extra}] extra")
    return entry.build(lf_settings(entry.name, **options))


@pytest.mark.parametrize("entry", METHODS, ids=[m.name for m in METHODS])
def test_every_registered_method_passes(entry):
    f = built(entry)
    assert isinstance(f, fl.SafetyFilter)
    check_safety_filter(f)
    check_safety_filter(f, n_robots=7, steps=12, dt=0.25, footprint=(3.0, 2.0), seed=5)


@pytest.mark.parametrize("entry", [m for m in METHODS if m.fields], ids=[m.name for m in METHODS if m.fields])
def test_every_method_passes_with_its_own_fields_set(entry):
    values = {"projection": 0.3, "margin": 0.0, "time_horizon": 1.5, "gamma": 2.0}
    check_safety_filter(built(entry, **{f.name: values[f.name] for f in entry.fields}))


@pytest.mark.parametrize(
    "f",
    [
        freeze_filter(SwarmParams()),
        freeze_filter(SwarmParams(rotate_when_frozen=True, steering="bicycle", gamma_max=0.5)),
        Guard(0.1),
        Guard(0.1, GuardSettings(obstacles=(Circle(0.0, 40.0, 3.0),), site=70.0, reverse=0.2)),
    ],
    ids=["swarm-freeze", "swarm-freeze-bicycle", "guard", "guard-with-world"],
)
def test_the_swarm_freeze_and_the_guard_pass(f):
    check_safety_filter(f, spacing=20.0)  # the guard's site is 70 m: the far-apart row must fit in it


class Spy:
    """A filter's calls, recorded: whether each changed a command."""

    def __init__(self, f):
        self.f, self.acted = f, []

    def reset(self, n):
        self.f.reset(n)

    def filter(self, t, poses, nominal, context):
        out = self.f.filter(t, poses, nominal, context)
        self.acted.append(not np.array_equal(out.commands, nominal))
        return out


@pytest.mark.parametrize("entry", METHODS[1:], ids=[m.name for m in METHODS[1:]])
def test_the_crowd_makes_every_filter_act(entry):
    """The check's first scene gives a filter something to do (else determinism would mean little)."""
    spy = Spy(built(entry))
    check_safety_filter(spy)
    assert any(spy.acted)
    assert not any(spy.acted[-2 * 20 :])  # the lone robot and the far-apart row: nothing to do


# -- broken filters ---------------------------------------------------------------------------------


class Base:
    """A pass-through to break in one way at a time."""

    def reset(self, n):
        self.calls = 0

    def outcome(self, cmd):
        n = cmd.shape[0]
        return fl.SafetyOutcome(commands=cmd, frozen=np.zeros(n, bool), released=np.zeros(n, bool))

    def filter(self, t, poses, nominal, context):
        self.calls += 1
        return self.outcome(np.array(nominal, dtype=float))


class WrongShape(Base):
    def filter(self, t, poses, nominal, context):
        return self.outcome(np.zeros((len(poses), 3)))


class OneRowShort(Base):
    def filter(self, t, poses, nominal, context):
        out = super().filter(t, poses, nominal, context)
        return fl.SafetyOutcome(commands=out.commands, frozen=out.frozen[:-1], released=out.released)


class Noisy(Base):
    def __init__(self):
        self.rng = np.random.default_rng()

    def filter(self, t, poses, nominal, context):
        cmd = np.array(nominal, dtype=float)
        if len(poses) > 1:  # only where robots are near each other, so that only determinism can fail
            cmd[:, 0] *= self.rng.uniform(0.5, 1.0, len(poses))
        return self.outcome(cmd)


class ForgetsNothing(Base):
    """Slows down more with every call, and reset does not start the count again."""

    calls = 0

    def reset(self, n):
        pass

    def filter(self, t, poses, nominal, context):
        self.calls += 1
        cmd = np.array(nominal, dtype=float)
        if len(poses) > 1 and np.hypot(*(poses[0, :2] - poses[1, :2])) < 10.0:
            cmd[:, 0] /= self.calls
        return self.outcome(cmd)


class ClipsEverything(Base):
    """Saturates every command to 0.25 m/s, near or not: a lone robot's command changes."""

    def filter(self, t, poses, nominal, context):
        return self.outcome(np.clip(np.array(nominal, dtype=float), -0.25, 0.25))


class WritesInPlace(Base):
    def filter(self, t, poses, nominal, context):
        nominal[:, 1] = 0.0
        return self.outcome(np.array(nominal, dtype=float))


class FreezesTheLoner(Base):
    def filter(self, t, poses, nominal, context):
        n = len(poses)
        return fl.SafetyOutcome(
            commands=np.array(nominal, dtype=float), frozen=np.full(n, n == 1), released=np.zeros(n, bool)
        )


class ReturnsATuple(Base):
    def filter(self, t, poses, nominal, context):
        return np.array(nominal, dtype=float), np.zeros(len(poses), bool)


class Infinite(Base):
    def filter(self, t, poses, nominal, context):
        cmd = np.array(nominal, dtype=float)
        cmd[0, 0] = np.inf
        return self.outcome(cmd)


class NoReset:
    def filter(self, t, poses, nominal, context):
        return None


#: Broken filters and the start of the line each gets.
BROKEN = [
    (WrongShape(), r"WrongShape, crowd, step 0: commands have shape \(4, 3\), expected \(4, 2\)"),
    (
        OneRowShort(),
        r"OneRowShort, crowd, step 0: frozen has shape \(3,\) and dtype bool, expected \(4,\) bool",
    ),
    (Noisy(), r"Noisy, crowd after reset, step 0: the same inputs gave other commands: .*deterministic"),
    (ForgetsNothing(), r"ForgetsNothing, crowd after reset, step 0: the same inputs gave other commands"),
    (
        ClipsEverything(),
        r"ClipsEverything, lone robot, step 0: robot 0's command \(0.3, 0.2\) came back as \(0.25,",
    ),
    (
        WritesInPlace(),
        r"WritesInPlace, crowd, step 0: filter changed its poses or nominal argument in place",
    ),
    (
        FreezesTheLoner(),
        r"FreezesTheLoner, lone robot, step 0: a robot is marked frozen with no robot near",
    ),
    (ReturnsATuple(), r"ReturnsATuple, crowd, step 0: filter returned tuple, expected a SafetyOutcome"),
    (
        Infinite(),
        r"Infinite, crowd, step 0: commands must be finite floats, got dtype float64 with 1 non",
    ),
    (NoReset(), r"NoReset: not a SafetyFilter: it needs reset\(n_robots\) and filter"),
]


@pytest.mark.parametrize(("f", "message"), BROKEN, ids=[type(f).__name__ for f, _ in BROKEN])
def test_a_broken_filter_is_caught_in_one_line(f, message):
    with pytest.raises(SafetyCheckError, match=message) as caught:
        check_safety_filter(f)
    assert "\n" not in str(caught.value)
    assert isinstance(caught.value, AssertionError)  # pytest shows it as a failed check


def test_a_filter_that_alters_a_lone_robot_is_caught_at_the_lone_robot():
    class Bias(Base):
        def filter(self, t, poses, nominal, context):
            cmd = np.array(nominal, dtype=float)
            if len(poses) == 1:
                cmd[0, 1] += 1e-9  # even a tiny change is a change
            return self.outcome(cmd)

    with pytest.raises(SafetyCheckError) as caught:
        check_safety_filter(Bias())
    assert str(caught.value).startswith("Bias, lone robot, step 0: robot 0's command (0.3, 0.2) came back as")


def test_a_filter_that_acts_on_far_robots_is_caught_far_apart():
    class Wide(Base):
        def filter(self, t, poses, nominal, context):
            cmd = np.array(nominal, dtype=float)
            if len(poses) > 1:
                cmd[:, 0] *= 0.5  # "slows everyone when anyone else exists"
            return self.outcome(cmd)

    with pytest.raises(SafetyCheckError, match=r"Wide, far apart, step 0: robot 0's command"):
        check_safety_filter(Wide())


def test_the_scene_parameters_are_checked():
    with pytest.raises(ValueError, match="n_robots >= 2"):
        check_safety_filter(Base(), n_robots=1)


def test_the_check_is_exported_where_a_user_looks():
    import formationlab.control.safety as safety

    assert fl.check_safety_filter is safety.check_safety_filter is check_safety_filter
    assert "check_safety_filter" in fl.__all__
    assert "check_safety_filter" in safety.__all__
