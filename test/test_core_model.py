"""Robot model (paper eq. 1, 2), its parameters and limits, and the plants."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from unicycle_control.core.model import (
    PIONEER_3DX_THETA,
    DynamicPlant,
    KinematicPlant,
    Limits,
    PlantState,
    RobotParams,
    dynamics_rhs,
    dynamic_coefficients,
    make_plant,
    theta_from_physical,
)

ROBOT = RobotParams()
LIM = ROBOT.limits

# A hand-made robot: Ra/ka = 4 makes the formulas easy to follow.
PHYSICAL = dict(m=10.0, Iz=0.5, Ra=2.0, ka=0.5, kb=0.5, Be=0.1, Ie=0.01, r=0.1, d=0.4, b=0.05,
                kPT=10.0, kPR=10.0, kDT=0.1, kDR=0.2)


# --- parameters -------------------------------------------------------------

def test_theta_from_physical_matches_a_hand_computed_example():
    # Ra/ka = 4
    # th1 = (4 (m r^2 + 2 Ie) + 2 r kDT) / (2 r kPT)             = (4*0.12 + 0.02) / 2  = 0.25
    # th2 = (4 (Ie d^2 + 2 r^2 (Iz + m b^2)) + 2 r d kDR) / (2 r d kPR)
    #     = (4 (0.0016 + 0.02*0.525) + 0.016) / 0.8               = 0.0644 / 0.8       = 0.0805
    # th3 = 4 m b r / (2 kPT)                                       = 0.2 / 20           = 0.01
    # th4 = 4 (ka kb / Ra + Be) / (r kPT) + 1                       = 4*0.225 / 1 + 1    = 1.9
    # th5 = 4 m b r / (d kPR)                                       = 0.2 / 4            = 0.05
    # th6 = 4 (ka kb / Ra + Be) d / (2 r kPR) + 1                   = 0.36 / 2 + 1       = 1.18
    theta = theta_from_physical(**PHYSICAL)
    assert theta == pytest.approx((0.25, 0.0805, 0.01, 1.9, 0.05, 1.18), rel=1e-12)
    RobotParams(theta=theta)  # a valid robot


def test_centre_of_mass_on_the_wheel_axis_gives_theta3_and_theta5_zero():
    theta = theta_from_physical(**{**PHYSICAL, "b": 0.0})
    assert theta[2] == 0.0 and theta[4] == 0.0
    assert all(theta[i] > 0.0 for i in (0, 1, 3, 5))


def test_theta3_and_theta5_take_the_sign_of_b():
    theta = theta_from_physical(**{**PHYSICAL, "b": -0.05})
    assert theta[2] == pytest.approx(-0.01) and theta[4] == pytest.approx(-0.05)


def test_without_derivative_gains_theta1_and_theta2_lose_their_kd_terms():
    theta = theta_from_physical(**{**PHYSICAL, "kDT": 0.0, "kDR": 0.0})
    assert theta[0] == pytest.approx(0.48 / 2.0)
    assert theta[1] == pytest.approx(0.0484 / 0.8)


@pytest.mark.parametrize("gain", ["kPT", "kPR"])
@pytest.mark.parametrize("value", [0.0, -1.0])
def test_non_positive_proportional_gain_is_refused(gain, value):
    with pytest.raises(ValueError, match="proportional"):
        theta_from_physical(**{**PHYSICAL, gain: value})


def test_default_robot_is_the_identified_pioneer_3dx():
    assert ROBOT.theta == pytest.approx((0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768))
    assert ROBOT.a == 0.2
    assert (LIM.u_max, LIM.w_max, LIM.du_max, LIM.dw_max) == (0.75, 1.745, 0.3, 1.745)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(theta=(1.0, 2.0, 3.0)), "6 finite"),
        (dict(theta=(0.26, 0.25, 0.0, 1.0, 0.0, math.nan)), "6 finite"),
        (dict(theta=(0.0, 0.25, 0.0, 1.0, 0.0, 1.0)), "theta1"),
        (dict(theta=(0.26, 0.25, 0.0, -1.0, 0.0, 1.0)), "theta4"),
        (dict(a=0.0), "a must be positive"),
        (dict(a=-0.2), "a must be positive"),
    ],
)
def test_bad_robot_parameters_are_refused(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        RobotParams(**kwargs)


@pytest.mark.parametrize("name", ["u_max", "w_max", "du_max", "dw_max"])
@pytest.mark.parametrize("value", [0.0, -1.0, math.inf, math.nan])
def test_limits_must_be_positive_and_finite(name, value):
    with pytest.raises(ValueError, match=name):
        Limits(**{name: value})


# --- the plant's right-hand side (eq. 1) ------------------------------------

def rhs_eq1(state, u_ref, w_ref, theta=PIONEER_3DX_THETA, a=0.2):
    """Paper eq. 1 written out afresh, without limits."""
    x, y, psi, u, w = state
    t1, t2, t3, t4, t5, t6 = theta
    return np.array([
        u * math.cos(psi) - a * w * math.sin(psi),
        u * math.sin(psi) + a * w * math.cos(psi),
        w,
        t3 / t1 * w * w - t4 / t1 * u + u_ref / t1,
        -t5 / t2 * u * w - t6 / t2 * w + w_ref / t2,
    ])


def reference_rk4(state, u_ref, w_ref, dt, steps=1000):
    s = np.array(state, dtype=float)
    h = dt / steps
    for _ in range(steps):
        k1 = rhs_eq1(s, u_ref, w_ref)
        k2 = rhs_eq1(s + 0.5 * h * k1, u_ref, w_ref)
        k3 = rhs_eq1(s + 0.5 * h * k2, u_ref, w_ref)
        k4 = rhs_eq1(s + h * k3, u_ref, w_ref)
        s = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return s


# Commands chosen so that no limit is reached over the period: |u'| < 0.3, |w'| < 1.745.
FREE_START = PlantState(0.3, -0.1, 0.4, 0.1, 0.2)
FREE_CMD = (0.12, 0.3)


def test_free_start_is_really_inside_the_limits():
    d = rhs_eq1(FREE_START, *FREE_CMD)
    assert abs(d[3]) < 0.5 * LIM.du_max and abs(d[4]) < 0.5 * LIM.dw_max


def test_dynamic_plant_step_matches_a_fine_rk4_of_eq1_with_fourth_order_error():
    ref = reference_rk4(FREE_START, *FREE_CMD, 0.1)  # 1000 RK4 steps: exact to rounding here
    errors = {}
    for substeps in (1, 10):
        got = np.array(DynamicPlant(ROBOT, FREE_START, substeps=substeps).step(*FREE_CMD, 0.1))
        errors[substeps] = np.max(np.abs(got - ref))
    # One RK4 step of 0.1 s against the 0.26 s time constant theta1/theta4: ~1e-5.
    assert errors[1] < 2e-5
    assert errors[10] < 2e-9
    assert errors[1] / errors[10] == pytest.approx(1e4, rel=0.5), "RK4: error / h^4"


def test_a_tiny_step_moves_the_state_by_dt_times_eq1():
    dt = 1e-6
    plant = DynamicPlant(ROBOT, FREE_START)
    got = (np.array(plant.step(*FREE_CMD, dt)) - np.array(FREE_START)) / dt
    # Hand-integrated: x' = u cos psi - a w sin psi = 0.1 cos 0.4 - 0.2*0.2 sin 0.4, ...
    c, s = math.cos(0.4), math.sin(0.4)
    t1, t2, t3, t4, t5, t6 = PIONEER_3DX_THETA
    expected = [0.1 * c - 0.04 * s, 0.1 * s + 0.04 * c, 0.2,
                t3 / t1 * 0.04 - t4 / t1 * 0.1 + 0.12 / t1,
                -t5 / t2 * 0.02 - t6 / t2 * 0.2 + 0.3 / t2]
    np.testing.assert_allclose(got, expected, rtol=0.0, atol=1e-5)


def test_straight_command_settles_at_u_ref_over_theta4():
    """w = 0: u' = 0 at u = u_ref / theta4, and the robot drives straight."""
    plant = DynamicPlant(ROBOT, PlantState(0.0, 0.0, 0.0))
    for _ in range(300):
        state = plant.step(0.4, 0.0, 0.1)
    assert state.u == pytest.approx(0.4 / PIONEER_3DX_THETA[3], rel=1e-9)
    assert state.w == 0.0 and state.y == 0.0 and state.psi == 0.0


def test_turning_command_settles_at_the_coupled_equilibrium_of_eq1():
    """u_ref = 0, w_ref = 1: theta3 w^2 = theta4 u and w (theta6 + theta5 u) = w_ref;
    theta3 < 0 makes the robot back off slightly while it turns."""
    t1, t2, t3, t4, t5, t6 = PIONEER_3DX_THETA
    w_eq, u_eq = 1.0 / t6, 0.0
    for _ in range(50):  # fixed point of the two conditions
        u_eq = t3 * w_eq**2 / t4
        w_eq = 1.0 / (t6 + t5 * u_eq)
    plant = DynamicPlant(ROBOT, PlantState(0.0, 0.0, 0.0))
    for _ in range(300):
        state = plant.step(0.0, 1.0, 0.1)
    assert u_eq < 0.0
    assert state.u == pytest.approx(u_eq, rel=1e-6)
    assert state.w == pytest.approx(w_eq, rel=1e-9)


def test_zero_command_at_rest_stays_at_rest():
    start = PlantState(1.0, 2.0, 0.5)
    for plant in (DynamicPlant(ROBOT, start), KinematicPlant(ROBOT, start)):
        for _ in range(10):
            state = plant.step(0.0, 0.0, 0.1)
        assert tuple(state) == (1.0, 2.0, 0.5, 0.0, 0.0)


# --- limits ------------------------------------------------------------------

def drive(plant, commands, dt=0.1):
    states = [plant.state]
    for u_cmd, w_cmd in commands:
        states.append(plant.step(u_cmd, w_cmd, dt))
    return np.array(states)


# Large, sign-changing commands: both velocity and acceleration limits are hit.
BANG = [(10.0, -10.0)] * 40 + [(-10.0, 10.0)] * 40 + [(5.0, 0.0)] * 20 + [(0.0, 0.0)] * 20


@pytest.mark.parametrize("model, substeps", list(itertools.product(["dynamic", "kinematic"], [1, 3])))
def test_velocities_never_exceed_their_limits(model, substeps):
    states = drive(make_plant(model, ROBOT, PlantState(0.0, 0.0, 0.0), substeps), BANG)
    assert np.max(np.abs(states[:, 3])) <= LIM.u_max, model
    assert np.max(np.abs(states[:, 4])) <= LIM.w_max, model
    assert np.max(np.abs(states[:, 3])) == LIM.u_max, f"{model}: the test should reach the limit"


@pytest.mark.parametrize("model, substeps", list(itertools.product(["dynamic", "kinematic"], [1, 3])))
def test_velocity_change_between_steps_never_exceeds_the_acceleration_limits(model, substeps):
    dt = 0.1
    states = drive(make_plant(model, ROBOT, PlantState(0.0, 0.0, 0.0), substeps), BANG, dt)
    du = np.abs(np.diff(states[:, 3])) / dt
    dw = np.abs(np.diff(states[:, 4])) / dt
    assert np.max(du) <= LIM.du_max * (1 + 1e-12), model
    assert np.max(dw) <= LIM.dw_max * (1 + 1e-12), model
    assert np.max(du) == pytest.approx(LIM.du_max), f"{model}: the test should reach the limit"


def test_dynamic_plant_integrator_saturates_without_overshoot():
    """Held at the limit with a positive demand, u stays exactly at u_max; a
    negative demand moves it off the limit at once (saturating integrator,
    not an integrator that winds up beyond the limit)."""
    plant = DynamicPlant(ROBOT, PlantState(0.0, 0.0, 0.0))
    states = drive(plant, [(10.0, 0.0)] * 40)
    at_limit = states[:, 3] == LIM.u_max
    assert at_limit[-10:].all()
    first = int(np.argmax(at_limit))
    assert at_limit[first:].all(), "once at the limit it stays there"
    state = plant.step(-10.0, 0.0, 0.1)
    assert state.u == pytest.approx(LIM.u_max - 0.1 * LIM.du_max)


def test_kinematic_plant_ramps_exactly_and_moves_h_by_the_exact_integral():
    # From rest along x with u_cmd = 1: u(t) = 0.3 t until 0.75 (t = 2.5 s), x = x0 + 0.15 t^2.
    plant = KinematicPlant(ROBOT, PlantState(0.2, 0.0, 0.0))
    s1 = plant.step(1.0, 0.0, 0.1)
    assert s1.u == pytest.approx(0.03, abs=1e-15)
    assert s1.x == pytest.approx(0.2 + 0.15 * 0.01, abs=1e-15)
    for _ in range(29):  # to t = 3 s: the ramp ended at 2.5 s
        state = plant.step(1.0, 0.0, 0.1)
    assert state.u == LIM.u_max
    assert state.x == pytest.approx(0.2 + 0.15 * 2.5**2 + 0.75 * 0.5, abs=1e-12)
    assert state.y == 0.0 and state.psi == 0.0


def test_kinematic_plant_splits_the_period_where_a_ramp_ends():
    # w from 0 toward 0.1 rad/s reaches it after 0.1/1.745 s, inside the first period.
    plant = KinematicPlant(ROBOT, PlantState(0.0, 0.0, 0.0))
    state = plant.step(0.0, 0.1, 0.1)
    tau = 0.1 / LIM.dw_max
    expected_psi = 0.5 * LIM.dw_max * tau**2 + 0.1 * (0.1 - tau)
    assert state.w == 0.1
    assert state.psi == pytest.approx(expected_psi, rel=1e-12)
    # Spinning in place keeps B fixed (at h0 - a (cos 0, sin 0) = (-0.2, 0)): h turns
    # about it, to the RK4 error of the pieces (psi is exact: psi' = w is linear in t).
    assert state.x - 0.2 * math.cos(state.psi) == pytest.approx(-0.2, abs=1e-9)
    assert state.y - 0.2 * math.sin(state.psi) == pytest.approx(0.0, abs=1e-9)


def test_kinematic_plant_clips_commands_to_the_velocity_limits():
    plant = KinematicPlant(ROBOT, PlantState(0.0, 0.0, 0.0, 0.75, 1.745))
    state = plant.step(3.0, -0.5, 0.1)
    assert state.u == LIM.u_max
    assert state.w == pytest.approx(1.745 - 0.1 * LIM.dw_max)


# --- construction errors -----------------------------------------------------

def test_unknown_plant_model_is_refused():
    with pytest.raises(ValueError, match="unknown plant model 'rigid'"):
        make_plant("rigid", ROBOT, PlantState(0.0, 0.0, 0.0))


@pytest.mark.parametrize("cls", [DynamicPlant, KinematicPlant])
def test_substeps_below_one_are_refused(cls):
    with pytest.raises(ValueError, match="substeps"):
        cls(ROBOT, PlantState(0.0, 0.0, 0.0), substeps=0)


# --- one plant for one robot or many ---------------------------------------

def test_the_plant_on_arrays_equals_the_plant_on_floats_robot_by_robot_also_at_the_limits():
    """State, commands and theta as arrays (one robot each) give what the
    float plant gives each robot (numpy's sin/cos against math's: rounding)."""
    rng = np.random.default_rng(3)
    n = 12
    thetas = np.asarray(PIONEER_3DX_THETA) * rng.uniform(0.7, 1.3, (n, 6))
    starts = [PlantState(*rng.uniform(-1, 1, 3), rng.uniform(-0.75, 0.75), rng.uniform(-1.7, 1.7)) for _ in range(n)]
    for substeps in (1, 3):
        plants = [DynamicPlant(RobotParams(theta=tuple(th)), s, substeps) for th, s in zip(thetas, starts)]
        batch = DynamicPlant(RobotParams(theta=tuple(thetas.T)), PlantState(*np.array(starts).T), substeps)
        for k in range(30):
            cmd = rng.uniform(-3, 3, (2, n))  # large: the limits are active
            batch.step(cmd[0], cmd[1], 0.1)
            for i, plant in enumerate(plants):
                plant.step(cmd[0, i], cmd[1, i], 0.1)
        got = np.array(batch.state).T
        want = np.array([p.state for p in plants])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_the_right_hand_side_is_eq1_inside_the_limits_and_never_pushes_past_a_velocity_limit():
    coef = dynamic_coefficients(PIONEER_3DX_THETA)
    lim = (LIM.du_max, LIM.dw_max, LIM.u_max, LIM.w_max)
    bu, bw = coef[2] * FREE_CMD[0], coef[5] * FREE_CMD[1]
    got = dynamics_rhs(FREE_START.psi, FREE_START.u, FREE_START.w, bu, bw, coef, 0.2, lim)
    np.testing.assert_allclose(got, rhs_eq1(FREE_START, *FREE_CMD), rtol=1e-14, atol=1e-16)
    # At u = u_max a positive demand gives u' = 0, a negative one passes (clipped to du_max).
    _, _, _, du_up, _ = dynamics_rhs(0.0, LIM.u_max, 0.0, coef[2] * 10.0, 0.0, coef, 0.2, lim)
    _, _, _, du_down, _ = dynamics_rhs(0.0, LIM.u_max, 0.0, coef[2] * -10.0, 0.0, coef, 0.2, lim)
    assert du_up == 0.0 and du_down == -LIM.du_max


def test_limits_active_names_the_limits_a_period_starts_on():
    plant = DynamicPlant(ROBOT, PlantState(0.0, 0.0, 0.0, LIM.u_max, 0.0))
    assert plant.limits_active(10.0, 0.0, 0.1) == (True, False, True, False)
    assert plant.limits_active(LIM.u_max * PIONEER_3DX_THETA[3], 0.0, 0.1) == (True, False, False, False)
    kin = KinematicPlant(ROBOT, PlantState(0.0, 0.0, 0.0))
    assert kin.limits_active(0.01, 5.0, 0.1) == (False, True, False, True)
