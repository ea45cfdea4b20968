"""The testbed twin's effects, each tested physically (docs/models.md, "The testbed twin's
effects"): the motor curve, a hysteresis loop and relaxation of the silicone, stiction, backlash,
the encoder grid, latency, noise from the env's generator, energy bookkeeping, and the ideal
plant untouched with ``effects=None``."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import softrigid.envs  # noqa: F401  (registers the envs)
from gymnasium.utils.env_checker import check_env
from softrigid.envs import _kernels
from softrigid.envs.effects import (
    EFFECT_NAMES,
    Friction,
    MotorCurve,
    TestbedEffects,
    commanded_current,
    delivered_torque,
    load_effects,
    motor_torque,
)
from softrigid.envs.robot_params import TestbedParams

TICK = 2 * math.pi / 4096


def _env(effects, **kw):
    return gym.make("softrigid/Testbed-v0", effects=effects, **kw).unwrapped


# ------------------------------------------------------------------------------------ loading
def test_the_preset_turns_on_the_data_files_effects_and_a_mapping_only_the_named_ones():
    fx = load_effects("testbed")
    assert set(fx.names) == {"motor", "friction", "backlash", "viscoelastic", "encoder", "latency"}
    assert fx.motor == MotorCurve()  # the data file's values are the documented defaults
    custom = load_effects({"friction": {"coulomb": 0.02, "stiction": 0.03}, "latency": True})
    assert custom.names == ("friction", "latency")
    assert custom.friction == Friction(coulomb=0.02, stiction=0.03, viscous=0.001)
    assert load_effects(None) is None


@pytest.mark.parametrize(
    "spec, match",
    [
        ("tesbed", "is not a preset; choose one of: testbed"),
        ({"frictoin": {}}, "unknown effect"),
        ({"friction": {"stiktion": 0.1}}, "unknown parameter"),
        ({"friction": {"coulomb": 0.02, "stiction": 0.01}}, "break-away torque >= coulomb"),
        ({"backlash": {"gap": -1.0}}, r"Backlash.gap=-1.0 is out of range"),
        ({"viscoelastic": {"relaxation_time": 0}}, "relaxation_time=0 is out of range"),
        ({"encoder": {"motor_ticks_per_rev": 4096.5}}, "not an integer"),
        ({"motor": {"stall_torque": 1.0}}, "above the graph's end"),
        ({"latency": {"steps": True}}, "not an integer"),
        ({"noise": 0.1}, "expected a dict of its parameters"),
        (3, "expected None, a preset name"),
    ],
)
def test_bad_effects_are_refused_at_construction(spec, match):
    with pytest.raises((ValueError, TypeError), match=match):
        gym.make("softrigid/Testbed-v0", effects=spec)


def test_effects_belong_to_the_testbed():
    with pytest.raises(TypeError, match="unexpected argument.*'effects'"):
        gym.make("softrigid/Finger-v0", effects="testbed")


def test_every_effect_name_has_a_table_in_the_data_file():
    fx = load_effects({name: None for name in EFFECT_NAMES})
    assert fx.names == EFFECT_NAMES


# ------------------------------------------------------------------------------------ motor
def test_commanded_current_sits_on_the_current_unit_and_stops_at_the_limit():
    m = MotorCurve()
    tau = np.linspace(-8.0, 8.0, 2001)
    i = commanded_current(tau, m)
    units = i / m.current_unit
    np.testing.assert_allclose(units, np.round(units), atol=1e-9)
    assert np.abs(units).max() == m.current_limit_units
    small = np.abs(tau) < 2.0  # inside the limit: the nominal conversion, to half a unit
    assert np.all(np.abs(i[small] - tau[small] / m.torque_constant) <= 0.5 * m.current_unit + 1e-15)


def test_motor_torque_follows_the_emanual_curve_with_its_offset_and_saturates_below_stall():
    m = MotorCurve()
    # The two points read off the e-Manual's graph, to the reading's precision.
    np.testing.assert_allclose(motor_torque([0.60, 1.50], m), [0.84, 2.45], atol=0.05)
    # No torque until the offset current is spent (the gear train's loss); odd in the current.
    assert motor_torque(0.1, m) == 0.0 and motor_torque(-0.1, m) == 0.0
    np.testing.assert_allclose(motor_torque(-1.0, m), -motor_torque(1.0, m))
    i = np.linspace(0.0, 10.0, 5001)
    t = motor_torque(i, m)
    assert np.all(np.diff(t) >= 0) and t.max() < m.stall_torque
    # Not linear near stall: beyond the graph's end the slope falls below the linear one.
    slope = np.diff(t) / np.diff(i)
    assert slope[i[:-1] > 2.5].max() < 0.9 / m.curve_slope
    # The commanded torque is not what arrives: the offset costs ~0.23 N m.
    expected = (1.0 / m.torque_constant - m.curve_offset) / m.curve_slope  # 0.77 N m
    assert delivered_torque(1.0, m) == pytest.approx(expected, abs=m.current_unit / m.curve_slope)
    assert delivered_torque(0.2, m) == 0.0


def test_the_kernels_motor_curve_equals_the_pure_function():
    m = MotorCurve()
    mp = m.kernel_params()
    tau = np.concatenate([np.linspace(-7, 7, 1401), [0.0, 0.2314, -0.2314, 5.7, -2.0]])
    got = np.array([_kernels.delivered_torque(float(t), mp) for t in tau])
    # The same quantization to the bit; the saturation's tanh to the last ulp (libm vs NumPy).
    np.testing.assert_allclose(got, delivered_torque(tau, m), rtol=1e-15, atol=0)


# ------------------------------------------------------------------------------------ silicone
def _held_sweep(effects, period=8.0, amplitude=0.3, cycles=2):
    """Link 2 clamped at 0, link 1 driven along a slow triangle of ``amplitude`` by a stiff PD;
    returns (delta, coupling force) over the last cycle."""
    p = TestbedParams()
    model = p.build("linear", locked=(False, True), effects=effects)
    x = model.initial_state(np.zeros((1, 2)))
    dt, steps = 0.002, int(cycles * period / 0.002)
    deltas, forces = [], []
    for k in range(steps):
        t = k * dt
        phase = (t / period) % 1.0
        ref = amplitude * (
            4 * phase if phase < 0.25 else 2 - 4 * phase if phase < 0.75 else 4 * phase - 4
        )
        tau = 30.0 * (ref - x[0, 0]) - 1.0 * x[0, 2]
        model.step(x, np.array([[tau, 0.0]]), dt, 2)
        if t >= (cycles - 1) * period:
            deltas.append(model.coupling_deltas(x[:, :2])[0, 0])
            forces.append(model.coupling_force(x)[0, 0])
    return np.array(deltas), np.array(forces)


def _loop_area(delta, force):
    return float(np.sum(0.5 * (force[1:] + force[:-1]) * np.diff(delta)))  # the work per cycle


def test_a_slow_triangle_sweep_draws_a_hysteresis_loop_of_positive_area():
    d, f = _held_sweep({"viscoelastic": {}})
    area = _loop_area(d, f)
    d0, f0 = _held_sweep(None)
    ideal = _loop_area(d0, f0)
    # The ideal spring returns its energy: no loop beyond the integration's rounding.
    assert abs(ideal) < 1e-6
    # A standard linear solid dissipates per cycle ~ k_m A^2 x (a fraction); clearly positive.
    assert area > 1e-4
    # And it goes the right way round: loading above unloading at the same delta.
    up = (np.diff(d, prepend=d[0]) > 0) & (np.abs(d) < 0.1)
    down = (np.diff(d, prepend=d[0]) < 0) & (np.abs(d) < 0.1)
    k = TestbedParams().coupling_stiffness[0]
    assert np.mean(f[up] - k * d[up]) > np.mean(f[down] - k * d[down])


def test_a_held_deflection_relaxes_with_the_relaxation_time():
    fx = load_effects({"viscoelastic": {"ratio": 0.3, "relaxation_time": 0.4}})
    p = TestbedParams()
    model = p.build("linear", locked=(True, True), effects=fx)
    x = model.initial_state(np.zeros((1, 2)))
    x[0, 0] = 0.2  # a step of deflection (the branch has not relaxed: z = 0)
    k = p.coupling_stiffness[0]
    f0 = model.coupling_force(x)[0, 0]
    assert f0 == pytest.approx((1 + 0.3) * k * 0.2)
    model.step(x, np.zeros((1, 2)), 0.4, 400)
    f1 = model.coupling_force(x)[0, 0]
    np.testing.assert_allclose(f1, k * 0.2 * (1 + 0.3 * math.exp(-1.0)), rtol=1e-9)
    model.step(x, np.zeros((1, 2)), 8.0, 8000)
    np.testing.assert_allclose(model.coupling_force(x)[0, 0], k * 0.2, rtol=1e-6)


@pytest.mark.parametrize("compiled", [True, False], ids=["kernel", "numpy"])
def test_energy_plus_dissipated_is_conserved_with_every_mechanical_effect(compiled):
    p = TestbedParams(damping=0.0)
    fx = load_effects({"viscoelastic": {}, "backlash": {}, "friction": {}})
    model = p.build("linear", effects=fx)
    x = model.initial_state(np.array([[0.4, -0.3]]))
    e0 = model.diagnostics(x, compiled=compiled)[0][0]
    model.step(x, np.zeros((1, 2)), 3.0, 3000, compiled=compiled)
    e1 = model.diagnostics(x, compiled=compiled)[0][0]
    dissipated = model.dissipated_energy(x)[0]
    assert dissipated > 0.2 * e0  # the effects took a good part of it
    # RK4's error on the gear's stiff, kinked dead zone (h omega ~ 0.85) is what remains: 0.3%
    # here; leaving any dissipation out would miss by a third or more.
    assert abs(e1 + dissipated - e0) < 1e-2 * e0


# ------------------------------------------------------------------------------------ friction
def test_a_torque_below_break_away_leaves_the_link_still_and_one_above_moves_it():
    fs = Friction().stiction
    env = _env({"friction": {}})
    env.reset(seed=0)
    for _ in range(100):
        obs, *_ = env.step(np.array([0.9 * fs]))
    assert obs[0] == 0.0 and obs[2] == 0.0
    env.reset(seed=0)
    for _ in range(10):
        obs, *_ = env.step(np.array([1.1 * fs]))
    assert obs[0] > 1e-4
    ideal = _env(None)  # the ideal plant moves under the small torque at once
    ideal.reset(seed=0)
    assert ideal.step(np.array([0.9 * fs]))[0][0] > 0


def test_coulomb_friction_brings_a_sliding_link_to_rest_sooner():
    stopped = {}
    for name, fx in (
        ("friction", {"friction": {"coulomb": 0.02, "stiction": 0.02}}),
        ("ideal", None),
    ):
        model = TestbedParams(damping=0.0, joint_stiffness=0.0, coupling_stiffness=1e-3).build(
            "linear", locked=(False, True), effects=fx
        )
        x = model.initial_state(np.zeros((1, 2)), np.array([[5.0, 0.0]]))
        model.step(x, np.zeros((1, 2)), 0.5, 500)  # 5 rad/s against 0.02 N m on 1e-3 kg m^2
        stopped[name] = x[0, 2]
    assert stopped["friction"] == 0.0 and stopped["ideal"] > 4.0


# ------------------------------------------------------------------------------------ backlash
def test_the_motor_crosses_the_play_before_the_link_moves():
    fx = load_effects({"backlash": {"gap": 0.007}})
    p = TestbedParams()
    model = p.build("linear", effects=fx)
    x = model.initial_state(np.zeros((1, 2)))
    tau = 0.01
    t_cross = math.sqrt(
        2 * 0.0035 * p.rotor_inertia / tau
    )  # the rotor's free run over half the play
    model.step(x, np.array([[tau, 0.0]]), 0.8 * t_cross, 40)
    assert x[0, 0] == 0.0 and x[0, 2] == 0.0  # the link has not felt the motor yet
    model.step(x, np.array([[tau, 0.0]]), 0.05, 50)
    assert x[0, 0] > 0.0
    ideal = p.build("linear")
    y = np.zeros((1, 4))
    ideal.step(y, np.array([[tau, 0.0]]), 0.8 * t_cross, 40)
    assert y[0, 0] > 0.0


# ------------------------------------------------------------------------------------ sensing
def test_observed_angles_sit_on_the_encoder_grid_and_the_true_state_does_not():
    env = _env("testbed", random_start=True)
    obs, _ = env.reset(seed=3)
    seen = [obs]
    for _ in range(30):
        obs, *_ = env.step(np.array([0.6]))
        seen.append(obs)
    seen = np.array(seen)
    ticks = seen[:, :2] / TICK
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)
    vel = seen[:, 2:4] / load_effects("testbed").encoder.velocity_unit
    np.testing.assert_allclose(vel, np.round(vel), atol=1e-9)
    true = env.state[0] / TICK
    assert np.abs(true - np.round(true)).max() > 1e-3


def test_latency_delays_the_observation_by_one_step():
    late, ideal = _env({"latency": {}}), _env(None)
    o_late, _ = late.reset(seed=1)
    o_ideal, _ = ideal.reset(seed=1)
    np.testing.assert_array_equal(o_late, o_ideal)  # at reset: the start
    prev = o_ideal
    for k in range(20):
        a = np.array([0.3 * math.sin(0.3 * k)])
        o_late, *_ = late.step(a)
        o_ideal, *_ = ideal.step(a)
        np.testing.assert_array_equal(o_late[:4], prev[:4])  # the state at the step's start
        prev = o_ideal
    assert not np.array_equal(o_late, o_ideal)


def test_two_periods_of_latency_delay_by_two():
    late, ideal = _env({"latency": {"steps": 2}}), _env(None)
    late.reset(seed=1)
    ideal.reset(seed=1)
    hist = [ideal.state]
    for _ in range(6):
        o, *_ = late.step(np.array([0.4]))
        ideal.step(np.array([0.4]))
        hist.append(ideal.state)
        q, qd = hist[max(0, len(hist) - 3)]
        np.testing.assert_array_equal(o[:4], np.concatenate([q, qd]))


def test_noise_comes_from_the_envs_generator():
    fx = {"noise": {}}
    a, b, c = _env(fx), _env(fx), _env(fx)
    oa = [a.reset(seed=5)[0]] + [a.step(np.array([0.1]))[0] for _ in range(5)]
    ob = [b.reset(seed=5)[0]] + [b.step(np.array([0.1]))[0] for _ in range(5)]
    oc = [c.reset(seed=6)[0]] + [c.step(np.array([0.1]))[0] for _ in range(5)]
    np.testing.assert_array_equal(oa, ob)
    assert not np.allclose(oa, oc)
    ideal = _env(None)
    oi = [ideal.reset(seed=5)[0]] + [ideal.step(np.array([0.1]))[0] for _ in range(5)]
    err = np.array(oa)[:, :2] - np.array(oi)[:, :2]
    assert 0.3e-3 < err.std() < 5e-3  # about the 1.5 mrad of the data file
    vec = gym.make_vec("softrigid/Testbed-v0", num_envs=3, effects=fx)
    ov, _ = vec.reset(seed=4)
    single = _env(fx)
    np.testing.assert_array_equal(ov[1], single.reset(seed=5)[0])
    steps = [vec.step(np.full((3, 1), 0.1))[0] for _ in range(5)]
    np.testing.assert_array_equal(np.array(steps)[:, 1], np.array(oa[1:]))


# ------------------------------------------------------------------------------------ envs
@pytest.mark.parametrize("env_id", ["softrigid/Testbed-v0", "softrigid/TestbedForce-v0"])
def test_check_env_passes_with_effects(env_id):
    check_env(gym.make(env_id, effects="testbed").unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", ["softrigid/Testbed-v0", "softrigid/TestbedForce-v0"])
def test_batched_copies_follow_the_single_env_with_effects(env_id):
    B = 20  # threaded (>= MIN_THREADED_BATCH)
    vec = gym.make_vec(env_id, num_envs=B, effects="testbed", random_start=True)
    ov, _ = vec.reset(seed=10)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, size=(30, B, 1))
    traj = [ov] + [vec.step(a)[0] for a in acts]
    for i in (0, 7, 19):
        env = gym.make(env_id, effects="testbed", random_start=True).unwrapped
        o, _ = env.reset(seed=10 + i)
        mine = [o] + [env.step(a[i])[0] for a in acts]
        np.testing.assert_allclose(np.array(traj)[:, i], mine, rtol=0, atol=1e-12)


def test_info_reports_the_dissipated_energy_and_the_delivered_torque():
    env = _env("testbed")
    env.reset(seed=0)
    for _ in range(50):
        *_, info = env.step(np.array([0.8]))
    assert info["dissipated_energy"] > 0
    np.testing.assert_allclose(info["motor_torque"], delivered_torque(0.8, MotorCurve()))
    assert info["motor_torque"][0] < 0.8  # the offset of the e-Manual curve
    ideal = _env(None)
    ideal.reset(seed=0)
    info = ideal.step(np.array([0.8]))[4]
    assert "dissipated_energy" not in info and "motor_torque" not in info


def test_effects_none_keeps_the_ideal_plant_bit_for_bit():
    """The env without effects, with ``effects=None`` and with an empty mapping all run the
    unchanged ideal kernel: the same floats as ``MultibodyModel.step`` on the ideal model."""
    envs = [
        gym.make("softrigid/Testbed-v0").unwrapped,
        _env(None),
        _env({}),
    ]
    model = TestbedParams().build("linear")
    assert model.effects is None and model.state_dim == 4
    x = np.zeros((1, 4))
    outs = [[e.reset(seed=2)[0]] for e in envs]
    for k in range(40):
        tau = 0.5 * math.sin(0.2 * k)
        for e, o in zip(envs, outs):
            o.append(e.step(np.array([tau]))[0])
        model.step(x, np.array([[tau, 0.0]]), 0.01, 10)
        np.testing.assert_array_equal(outs[0][-1][:4], x[0])
    for o in outs[1:]:
        np.testing.assert_array_equal(np.array(o), np.array(outs[0]))
    assert isinstance(load_effects({}), TestbedEffects)
