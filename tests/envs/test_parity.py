"""Cross-cutting: one equation, three forms. The compiled kernels, their NumPy twin and
``MultibodyModel`` agree on every robot x coupling x walls/locked combination, and the fused env
step keeps the step contract (``step_contract``: reward terms, status, columns) for every status."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import softrigid.envs as se
from accel_check import assert_accel_equals_forward_dynamics
from robots_under_test import COUPLINGS, ROBOTS
from softrigid.envs import _kernels, dispatch
from softrigid.envs.step_contract import (
    REWARD_WEIGHTS,
    STATUS_NON_FINITE,
    STATUS_OK,
    STATUS_RANGE,
    StepLayout,
    reward_terms,
    step_status,
)
from tolerances import SAME_FORMULA


def _variants():
    """(id, model) for every robot x coupling, plus the testbed with its wall and/or clamp."""
    out = []
    for name in ROBOTS:
        for coupling in COUPLINGS:
            out.append((f"{name}-{coupling}", name, coupling, "plain"))
    for coupling in COUPLINGS:
        for extra in ("wall", "locked", "wall+locked"):
            out.append((f"testbed-{coupling}-{extra}", "testbed", coupling, extra))
    return out


VARIANTS = _variants()


def _model(robot, coupling, extra, **overrides):
    params = ROBOTS[robot](**overrides)
    walls = (params.force_wall(),) if "wall" in extra else ()
    locked = (False, True) if "locked" in extra else None
    return params.build(coupling, walls=walls, locked=locked)


def _states(model, B=5, seed=0):
    """Random states inside every coupling's valid range, some pushing into the wall."""
    rng = np.random.default_rng(seed)
    q = np.array(model.joint_rest) + rng.uniform(-0.4, 0.4, (B, model.n))
    qd = rng.uniform(-1.0, 1.0, (B, model.n))
    for w in model.walls:  # a state already pressing the wall (its link just past the angle)
        q[0, w.link] = w.angle + 0.002 * w.side
        qd[0, w.link] = 0.3 * w.side
    if any(model.locked):
        qd[:, np.array(model.locked)] = 0.0
    assert model.in_valid_range(q).all()
    return q, qd


@pytest.fixture(params=VARIANTS, ids=[v[0] for v in VARIANTS])
def model(request):
    _, robot, coupling, extra = request.param
    return _model(robot, coupling, extra)


def test_accel_kernel_equals_forward_dynamics(model):
    q, qd = _states(model)
    u = np.random.default_rng(1).normal(size=q.shape)
    assert_accel_equals_forward_dynamics(model, q, qd, u)


def test_rk4_serial_parallel_and_numpy_agree(model):
    q, qd = _states(model)
    X = np.concatenate([q, qd], axis=1)
    U = np.random.default_rng(2).normal(scale=0.05, size=q.shape)
    results = {}
    for label, kwargs in (
        ("numpy", {"compiled": False}),
        ("serial", {}),
        ("parallel", {"parallel": True}),
    ):
        x = X.copy()
        model.step(x, U, 0.02, 20, **kwargs)
        results[label] = x
    for label in ("serial", "parallel"):
        np.testing.assert_allclose(
            results[label], results["numpy"], rtol=SAME_FORMULA, atol=SAME_FORMULA
        )


def test_each_size_specialization_equals_the_generic_kernel(model):
    """The integrator compiled with ``n`` a constant (``size_tag``: loops unrolled) and the one
    that reads ``n`` at run time are the same arithmetic: their trajectories agree, the fused env
    step included."""
    q, qd = _states(model)
    X = np.concatenate([q, qd], axis=1)
    U = np.random.default_rng(3).normal(scale=0.05, size=q.shape)
    fp, ip, tag = model.kernel_params
    assert tag.ndim == model.n  # every shipped robot has its own specialization
    generic = np.empty(())  # ndim 0: n read at run time
    for kernel_tag in (tag, generic):
        x = X.copy()
        _kernels.rk4_serial(x, U, 0.001, 20, fp, ip, kernel_tag)
        if kernel_tag is tag:
            specialized = x
    np.testing.assert_allclose(specialized, x, rtol=SAME_FORMULA, atol=SAME_FORMULA)
    assert np.abs(specialized - X).max() > 1e-3  # it moved


def test_a_tree_larger_than_the_unrolled_sizes_runs_the_generic_kernel():
    params = se.FlipperParams(n_rays=5, ray_angles=(0.6, 0.3, 0.0, -0.3, -0.6))
    model = params.build("neo_hookean")
    assert model.n > _kernels.MAX_UNROLLED and model.kernel_params[2].ndim == 0
    q, qd = _states(model)
    X = np.concatenate([q, qd], axis=1)
    U = np.random.default_rng(5).normal(scale=0.05, size=q.shape)
    compiled, twin = X.copy(), X.copy()
    model.step(compiled, U, 0.02, 20)
    model.step(twin, U, 0.02, 20, compiled=False)
    np.testing.assert_allclose(compiled, twin, rtol=SAME_FORMULA, atol=SAME_FORMULA)


def test_diagnostics_kernel_equals_numpy(model):
    """Energy (every coupling's phi, the wall potential), deltas and contact forces."""
    q, qd = _states(model)
    X = np.concatenate([q, qd], axis=1)
    compiled = model.diagnostics(X)
    numpy_form = model.diagnostics(X, compiled=False)
    for a, b in zip(compiled, numpy_form):
        np.testing.assert_allclose(a, b, rtol=SAME_FORMULA, atol=SAME_FORMULA)
    np.testing.assert_allclose(
        compiled[0], model.energy(q, qd), rtol=SAME_FORMULA, atol=SAME_FORMULA
    )
    if model.walls:
        assert compiled[2][0, 0] > 0  # the state pressing the wall has a force


def _env_steps(model, force_task=False, weights=None):
    layout = StepLayout(
        n=model.n, m=model.m, goal_dim=1 if force_task else model.m, n_walls=len(model.walls),
        n_couplings=len(model.couplings),
    )  # fmt: skip
    kwargs = dict(
        dt=0.01,
        substeps=10,
        force_task=force_task,
        weights=weights or dict(REWARD_WEIGHTS),
        torque_limit=np.full(model.m, 0.7),
        batch=5,
    )
    compiled = dispatch.make_env_step(model, layout, **kwargs)
    twin = dispatch.make_env_step(model, layout, compiled=False, **kwargs)
    parallel = dispatch.make_env_step(model, layout, parallel=True, **kwargs)
    assert isinstance(compiled, dispatch.CompiledEnvStep)
    assert isinstance(twin, dispatch.NumpyEnvStep)
    return layout, {"compiled": compiled, "twin": twin, "parallel": parallel}


def _contract(model, layout, X0, act, ext, goal, ref, force_task, weights, lim):
    """What the step contract says the outcome is, built from MultibodyModel alone."""
    tau = np.clip(act, -lim, lim)
    u = ext.copy()
    u[:, list(model.actuated)] += tau
    X = X0.copy()
    model.integrate_numpy(X, u, 0.01, 10)
    energy, delta, force = model.diagnostics_numpy(X)
    finite = np.isfinite(X).all(axis=1) & np.isfinite(energy)
    X[~finite] = X0[~finite]
    energy, delta, force = model.diagnostics_numpy(X)
    status = step_status(finite, delta, *model.valid_range)
    err = force[:, :1] - ref if force_task else X[:, list(model.actuated)] - ref
    terms = reward_terms(err, X[:, model.n :], tau, lim, weights)
    out = layout.buffer(X.shape[0])
    layout.pack(out, X, goal, tau, energy, terms, status, force, delta)
    return X, out


@pytest.mark.parametrize("force_task", [False, True], ids=["regulate", "force"])
def test_env_step_kernel_twin_and_contract_agree(model, force_task):
    if force_task and not model.walls:
        pytest.skip("the force task needs a wall")
    weights = {"error": 0.7, "velocity": 0.03, "torque": 0.2}  # not the defaults: all are read
    layout, steps = _env_steps(model, force_task, weights)
    q, qd = _states(model)
    X0 = np.concatenate([q, qd], axis=1)
    rng = np.random.default_rng(3)
    act = rng.uniform(-1.0, 1.0, (5, model.m))  # some beyond the 0.7 N m limit: clipped
    ext = rng.normal(scale=0.01, size=(5, model.n))
    goal = rng.uniform(-0.5, 0.5, (5, layout.goal_dim))
    ref = goal[:, : (1 if force_task else model.m)]
    lim = np.full(model.m, 0.7)
    X_expected, out_expected = _contract(
        model, layout, X0, act, ext, goal, ref, force_task, weights, lim
    )
    for label, step in steps.items():
        X, out = X0.copy(), layout.buffer(5)
        assert step(X, act, ext, goal, ref, out)
        np.testing.assert_allclose(
            X, X_expected, rtol=SAME_FORMULA, atol=SAME_FORMULA, err_msg=label
        )
        np.testing.assert_allclose(
            out, out_expected, rtol=SAME_FORMULA, atol=SAME_FORMULA, err_msg=label
        )
        assert np.all(out[:, layout.column("status")] == STATUS_OK)
        assert np.all(np.abs(out[:, layout.tau]) <= 0.7)


def _status_case(model, case):
    """A start state (1, 2n) whose next step has the status ``case``."""
    q, qd = _states(model, B=1)
    if case == "non_finite":
        qd[:] = 1e200  # the integration overflows
        return np.concatenate([q, qd], axis=1), STATUS_NON_FINITE
    elements = [int(e) for e in case.split("-")[1].split("+")]
    e = min(elements)  # when several leave at once, the status names the first
    lo, hi = model.couplings[e].model.valid_range
    # delta_e just below its upper bound and moving up fast, every other delta at rest: then
    # the elements named, and only they, leave the range on this step
    C = np.array([el.c for el in model.couplings])
    unit = np.eye(len(model.couplings))[elements].sum(axis=0)
    q = np.array(model.joint_rest)[None] + np.linalg.pinv(C) @ ((hi - 0.02) * unit)
    qd = (np.linalg.pinv(C) @ (50.0 * unit))[None]
    assert model.in_valid_range(q).all()
    return np.concatenate([q, qd], axis=1), STATUS_RANGE + e


def _cases(model):
    E = len(model.couplings)
    both = [f"range-{E - 1}+0"] if E > 1 else []
    return ["non_finite"] + [f"range-{e}" for e in range(E)] + both


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # the overflow is the point
@pytest.mark.parametrize("coupling", COUPLINGS)
@pytest.mark.parametrize("robot", list(ROBOTS))
def test_every_status_same_in_kernel_twin_and_contract(robot, coupling):
    stiff = _model(robot, coupling, "plain")
    # a coupling of zero stiffness, so a fast link crosses the range's bound: with any stiffness
    # the neo-Hookean law's barrier (tan(delta) -> inf near pi/2) turns the link back first
    soft = _model(robot, coupling, "plain", coupling_stiffness=0.0)
    for case in _cases(stiff):
        if case.startswith("range") and coupling != "neo_hookean":
            continue  # only the neo-Hookean law has a bounded valid range
        model = stiff if case == "non_finite" else soft
        layout, steps = _env_steps(model)
        lim = np.full(model.m, 0.7)
        X0, status = _status_case(model, case)
        act = np.zeros((1, model.m))
        ext = np.zeros((1, model.n))
        goal = np.zeros((1, layout.goal_dim))
        X_expected, out_expected = _contract(
            model, layout, X0, act, ext, goal, goal, False, dict(REWARD_WEIGHTS), lim
        )
        assert out_expected[0, layout.column("status")] == status, case
        for label, step in steps.items():
            X, out = X0.copy(), layout.buffer(1)
            assert step(X, act, ext, goal, goal, out)
            assert out[0, layout.column("status")] == status, (label, case)
            if status == STATUS_NON_FINITE:  # put back to the last finite state
                np.testing.assert_array_equal(X, X0, err_msg=label)
            assert np.isfinite(out[:, : layout.obs_dim]).all(), (label, case)  # no NaN observed
            np.testing.assert_allclose(
                out, out_expected, rtol=SAME_FORMULA, atol=SAME_FORMULA, err_msg=f"{label} {case}"
            )


def test_a_non_finite_action_is_refused_by_both_forms_touching_nothing():
    model = _model("finger", "linear", "plain")
    layout, steps = _env_steps(model)
    q, qd = _states(model)
    X0 = np.concatenate([q, qd], axis=1)
    act = np.zeros((5, 2))
    act[3, 1] = np.nan
    for label, step in steps.items():
        X, out = X0.copy(), layout.buffer(5)
        assert not step(X, act, np.zeros((5, 3)), np.zeros((5, 2)), np.zeros((5, 2)), out)
        np.testing.assert_array_equal(X, X0, err_msg=label)
        assert not out.any(), label


def test_layout_columns_are_disjoint_and_cover_the_buffer():
    lay = StepLayout(n=6, m=1, goal_dim=3, n_walls=2, n_couplings=4)
    cols = list(range(lay.obs_dim)) + list(range(lay.width))[lay.tau]
    cols += [lay.column(c) for c in StepLayout.SCALARS]
    cols += list(range(lay.width))[lay.force] + list(range(lay.width))[lay.delta]
    assert sorted(cols) == list(range(lay.width))
    assert lay.width == 12 + 3 + 1 + 6 + 2 + 4


def test_replace_builds_its_own_derived_state_and_leaves_the_original_intact():
    model = se.FingerParams().build("neo_hookean")
    q = np.array([0.1, 0.2, -0.3])
    before = model.elastic_force(q).copy()
    bare = dataclasses.replace(model, couplings=())
    assert bare.kernel_params[0].shape != model.kernel_params[0].shape
    np.testing.assert_array_equal(model.elastic_force(q), before)  # not corrupted
    assert len(bare.elastic_force(q)) == 3 and bare.valid_range[0].shape == (0,)
    with pytest.raises(ValueError, match="init=False"):
        dataclasses.replace(model, _derived={})  # not an init field: nothing to share


def test_compiled_equilibrium_equals_the_numpy_newton():
    from softrigid.envs.equilibrium import unactuated_equilibrium, unactuated_equilibrium_numpy

    for robot in ROBOTS:
        for coupling in COUPLINGS:
            model = ROBOTS[robot]().build(coupling)
            rng = np.random.default_rng(4)
            qbar = np.array(model.joint_rest)[list(model.actuated)] + rng.uniform(
                -0.5, 0.5, (6, model.m)
            )
            q_u0 = np.tile(np.array(model.joint_rest)[list(model.unactuated)], (6, 1))
            compiled = unactuated_equilibrium(model, qbar)
            numpy_form = unactuated_equilibrium_numpy(model, qbar, q_u0)
            np.testing.assert_allclose(
                compiled, numpy_form, atol=1e-9, err_msg=f"{robot} {coupling}"
            )


def test_tracking_refinement_equals_the_solver_and_fails_without_touching():
    """``dispatch.refine_equilibrium`` (a tracking step's compiled warm start) gives the full
    solver's ``q_u_eq`` for a moved ``qbar``; when a row cannot settle in the iterations it is
    given, it returns False and leaves every row of ``q_u_eq`` as it was."""
    from softrigid.envs.equilibrium import unactuated_equilibrium

    for robot in ROBOTS:
        for coupling in COUPLINGS:
            model = ROBOTS[robot]().build(coupling)
            rng = np.random.default_rng(6)
            rest = np.array(model.joint_rest)
            qbar0 = rest[list(model.actuated)] + rng.uniform(-0.3, 0.3, (4, model.m))
            qbar1 = qbar0 + 0.01  # one tracking step later
            q_u = unactuated_equilibrium(model, qbar0)
            expected = unactuated_equilibrium(model, qbar1)
            aidx = np.array(model.actuated, dtype=np.int64)
            uidx = np.array(model.unactuated, dtype=np.int64)
            Q = np.zeros((4, model.n))
            before = q_u.copy()
            assert not dispatch.refine_equilibrium(model, Q, qbar1 + 0.5, q_u, aidx, uidx, 1e-12, 0)
            np.testing.assert_array_equal(q_u, before, err_msg=f"{robot} {coupling}")
            tol = 1e-12 * max(1.0, model.force_scale)
            assert dispatch.refine_equilibrium(model, Q, qbar1, q_u, aidx, uidx, tol, 100)
            np.testing.assert_allclose(q_u, expected, atol=1e-9, err_msg=f"{robot} {coupling}")


def test_potential_gradient_and_hessian_kernel_equal_multibody(model):
    """What the compiled equilibrium Newton steps with: G + F_K and dG/dq + K."""
    q, _ = _states(model)
    P = _kernels.unpack(*model.kernel_params[:2])
    n = model.n
    theta, grad, H = np.empty(n), np.empty(n), np.empty((n, n))
    for b in range(q.shape[0]):
        _kernels._potential_derivatives(q[b], P, theta, grad, H)
        np.testing.assert_allclose(
            grad,
            model.gravity_force(q[b]) + model.elastic_force(q[b]),
            rtol=SAME_FORMULA,
            atol=SAME_FORMULA,
        )
        np.testing.assert_allclose(
            H,
            model.gravity_hessian(q[b]) + model.stiffness_hessian(q[b]),
            rtol=SAME_FORMULA,
            atol=SAME_FORMULA,
        )


# ------------------------------------------------------------------ the testbed twin's effects
EFFECT_VARIANTS = [
    (f"testbed-{coupling}-{extra}-effects", coupling, extra)
    for coupling in COUPLINGS
    for extra in ("plain", "wall", "locked")
]


def _effects_model(coupling, extra):
    from softrigid.envs.effects import load_effects

    params = ROBOTS["testbed"]()
    walls = (params.force_wall(),) if "wall" in extra else ()
    locked = (False, True) if "locked" in extra else None
    return params.build(coupling, walls=walls, locked=locked, effects=load_effects("testbed"))


def _effects_states(model, B=6):
    """Extended states: random, one at rest (stiction decides), one inside the gear's play."""
    q, qd = _states(model, B)
    q[1], qd[1] = model.joint_rest, 0.0  # at rest: the small torque below stays held
    X = model.initial_state(q, qd)
    X[2, 2 * model.n] += 0.05  # the Maxwell branch loaded
    X[3, 2 * model.n + 1] = 0.01  # the gear twisted past its play
    X[4, 2 * model.n + 2] = -0.5  # the rotor moving against the link
    return X


@pytest.mark.parametrize("coupling, extra", [v[1:] for v in EFFECT_VARIANTS],
                         ids=[v[0] for v in EFFECT_VARIANTS])  # fmt: skip
def test_effects_rk4_serial_parallel_and_numpy_agree(coupling, extra):
    model = _effects_model(coupling, extra)
    X0 = _effects_states(model)
    U = np.zeros((6, model.n))
    # Row 1 starts at rest under less than the break-away torque: held until the rotor, across
    # the play, strikes the gear (the stiction and the reversal branches both run).
    U[:, 0] = [0.3, 0.01, -0.2, 0.05, 0.0, 1.0]
    out = {}
    for label, kw in (
        ("serial", {}),
        ("parallel", {"parallel": True}),
        ("numpy", {"compiled": False}),
    ):
        X = X0.copy()
        model.step(X, U, 0.05, 50, **kw)
        out[label] = X
    for label in ("parallel", "numpy"):
        np.testing.assert_allclose(out[label], out["serial"], rtol=SAME_FORMULA,
                                   atol=SAME_FORMULA, err_msg=label)  # fmt: skip
    e_k = model.diagnostics(out["serial"])
    e_n = model.diagnostics(out["serial"], compiled=False)
    for a, b in zip(e_k, e_n):
        np.testing.assert_allclose(a, b, rtol=SAME_FORMULA, atol=SAME_FORMULA)


@pytest.mark.parametrize("force_task", [False, True], ids=["regulate", "force"])
def test_effects_env_step_kernel_and_twin_agree(force_task):
    from softrigid.envs.effects import load_effects, sensing_params

    fx = load_effects("testbed")
    model = _effects_model("neo_hookean", "wall" if force_task else "plain")
    layout = StepLayout(n=2, m=1, goal_dim=1, n_walls=len(model.walls), n_couplings=1)
    kwargs = dict(
        dt=0.01, substeps=10, force_task=force_task, weights=dict(REWARD_WEIGHTS),
        torque_limit=np.full(1, 2.0), batch=6, motor=fx.motor, sensing=sensing_params(fx, 2),
    )  # fmt: skip
    steps = {
        "compiled": dispatch.make_env_step(model, layout, **kwargs),
        "parallel": dispatch.make_env_step(model, layout, parallel=True, **kwargs),
        "twin": dispatch.make_env_step(model, layout, compiled=False, **kwargs),
    }
    X0 = _effects_states(model)
    act = np.array([[0.8], [0.1], [-2.5], [1.5], [0.0], [-0.4]])
    ext = np.zeros((6, 2))
    goal = np.full((6, 1), 0.5)
    got = {}
    for label, step in steps.items():
        X, out = X0.copy(), layout.buffer(6)
        for _ in range(3):
            assert step(X, act, ext, goal, goal, out)
        got[label] = (X, out, np.array(step.delivered, copy=True))
    X_ref, out_ref, d_ref = got["compiled"]
    for label in ("parallel", "twin"):
        X, out, d = got[label]
        np.testing.assert_allclose(X, X_ref, rtol=SAME_FORMULA, atol=SAME_FORMULA, err_msg=label)
        np.testing.assert_allclose(
            out, out_ref, rtol=SAME_FORMULA, atol=SAME_FORMULA, err_msg=label
        )
        np.testing.assert_allclose(d, d_ref, rtol=1e-15, err_msg=label)
    # The observation is the sensed state: on the encoder grid, one step late.
    ticks = out_ref[:, :2] / fx.encoder.angle_resolution()
    np.testing.assert_allclose(ticks, np.round(ticks), atol=1e-9)
    assert not np.allclose(out_ref[:, :2], X_ref[:, :2], atol=1e-3)
