"""The friction estimate from the car's dynamics: its tyre model, likelihood, posterior and
fusion with the context, alone and in the closed loop."""

from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pyarrow.parquet as pq
import pytest

from vlm_case.config import VlmCaseConfig
from vlm_case.estimation.config import FrictionEstimateConfig
from vlm_case.estimation.friction import FrictionEstimate, FrictionEstimator
from vlm_case.estimation.sensors import TyreReading
from vlm_case.estimation.tyre_likelihood import MU_GRID, log_likelihood
from vlm_case.experiments.runs import RunRecord, RunSpec, execute_run
from vlm_case.experiments.studies import friction
from vlm_case.loop.log_schema import RunLog
from vlm_case.scenarios.catalogue import paper_spec
from vlm_case.sim.plant import Plant
from vlm_case.validation import ConfigError
from vlm_case.vehicle.config import TyreConfig, VehicleConfig
from vlm_case.vehicle.state import PlantState, initial_state
from vlm_case.vehicle.tyres import lateral_force_pure, longitudinal_force_pure, normalised_force

TYRE = TyreConfig()
CONFIG = FrictionEstimateConfig(enabled=True)


def _reading(slip: float, force_x: float, angle: float = 0.0, force_y: float = 0.0) -> TyreReading:
    return TyreReading(
        slips=(slip, slip),
        slip_angles_rad=(angle, angle),
        forces_x=(force_x, force_x),
        force_y=force_y,
        loads_n=(7000.0, 7000.0),
        slip_std=0.0005,
        slip_angle_std_rad=0.002,
    )


def _longitudinal(slip: float, mu: float, load: float = 7000.0) -> float:
    """The plant's own force per unit load (slip measured positive braking)."""
    return float(longitudinal_force_pure(slip, load, mu, TYRE)) / load


@pytest.mark.parametrize("mu", [0.15, 0.4, 0.8])
@pytest.mark.parametrize("slip", [-0.03, -0.01, 0.005, 0.02, 0.1])
def test_the_nominal_tyre_is_the_plants(mu: float, slip: float) -> None:
    load = 6500.0
    predicted = normalised_force(
        TYRE.p_hx1 - slip, np.array([mu]), TYRE.p_kx1, TYRE.p_cx1, TYRE.p_ex1, load * TYRE.p_vx1
    )[0]
    assert predicted == pytest.approx(_longitudinal(slip, mu, load), abs=1e-9)
    lateral = normalised_force(abs(slip), np.array([mu]), abs(TYRE.p_ky1), TYRE.p_cy1, TYRE.p_ey1)
    assert lateral[0] == pytest.approx(abs(float(lateral_force_pure(slip, 1.0, mu, TYRE))), 1e-9)


@pytest.mark.parametrize(("mu", "share"), [(0.2, 0.85), (0.4, 0.8), (0.8, 0.7)])
def test_a_reading_near_the_peak_points_at_the_true_mu(mu: float, share: float) -> None:
    # The braking slip that carries `share` of the peak force, found on the plant's curve.
    slips = np.linspace(0.0, 0.2, 20001)
    forces = np.array([-_longitudinal(s, mu) for s in slips])
    slip = float(slips[np.argmax(forces >= share * mu)])
    reading = _reading(TYRE.p_hx1 - slip, _longitudinal(slip, mu))  # braking: both negative
    scores = log_likelihood(reading, TYRE, CONFIG)
    assert abs(MU_GRID[np.argmax(scores)] - mu) <= 0.03


def test_a_force_beyond_a_mus_peak_rules_that_mu_out() -> None:
    scores = log_likelihood(_reading(-0.02, -0.5), TYRE, CONFIG)
    assert scores[MU_GRID == 0.3][0] < scores[MU_GRID == 0.6][0] - 50.0


def test_a_tyre_far_from_its_peak_says_only_that_mu_carries_its_force() -> None:
    scores = log_likelihood(_reading(-0.003, -0.05, 0.002, 0.04), TYRE, CONFIG)
    delivered = np.hypot(0.05, 0.04)
    assert np.all(scores[delivered <= MU_GRID] == 0.0)
    assert np.all(scores[delivered > MU_GRID] < 0.0)


def test_a_wheel_locked_under_braking_is_not_read_sideways() -> None:
    # A locked wheel has lost its side force: a slip angle with little side force must not
    # read as a slippery road.
    locked = _reading(TYRE.p_hx1 - 1.0, -0.5 * 0.6, 0.03, 0.03)
    free = replace(locked, slips=(TYRE.p_hx1 - 0.01, TYRE.p_hx1 - 0.01), forces_x=(-0.2, -0.2))
    assert MU_GRID[np.argmax(log_likelihood(locked, TYRE, CONFIG))] > 0.4
    assert MU_GRID[np.argmax(log_likelihood(free, TYRE, CONFIG))] < 0.3


def _estimator(hold_s: float = 4.0) -> FrictionEstimator:
    return FrictionEstimator(CONFIG, VehicleConfig(), hold_s, seed=0)


def _drive(estimator: FrictionEstimator, mu: float, accel_mps2: float, seconds: float) -> None:
    vehicle = VehicleConfig()
    plant = Plant(vehicle)
    plant.reset(initial_state(vehicle, x_m=0.0, y_m=0.0, yaw_rad=0.0, speed_mps=20.0))
    previous = plant.state.speed_mps
    for _ in range(round(seconds / 0.05)):
        state = plant.advance(steer_rad=0.0, accel_mps2=accel_mps2, friction=mu)
        estimator.update(state, previous, 0.05, state.speed_mps * 0.05)
        previous = state.speed_mps


def test_braking_hard_on_snow_shows_the_snow() -> None:
    estimator = _estimator()
    _drive(estimator, mu=0.2, accel_mps2=-1.7, seconds=1.5)
    estimate = estimator.estimate
    assert estimate.high < 0.35
    assert abs(estimate.mean - 0.2) < 0.05


def test_locked_wheels_on_ice_show_the_ice() -> None:
    estimator = _estimator()
    _drive(estimator, mu=0.15, accel_mps2=-3.0, seconds=1.5)  # the wheels lock
    assert abs(estimator.estimate.mean - 0.15) < 0.03
    assert estimator.estimate.high < 0.25


def test_braking_on_a_dry_road_never_shows_less_grip() -> None:
    estimator = _estimator()
    _drive(estimator, mu=0.8, accel_mps2=-4.0, seconds=1.5)
    assert estimator.estimate.high > 0.8
    assert estimator.estimate.low > 0.3  # it shows at least the grip it used


def test_cruising_leaves_the_prior() -> None:
    estimator = _estimator()
    _drive(estimator, mu=0.2, accel_mps2=0.0, seconds=2.0)
    assert estimator.estimate.low < 0.1
    assert estimator.estimate.high > 1.1


def test_evidence_widens_with_distance_but_stays_put() -> None:
    estimator = _estimator()
    _drive(estimator, mu=0.2, accel_mps2=-1.7, seconds=1.5)
    before = estimator.estimate
    state = initial_state(VehicleConfig(), x_m=0.0, y_m=0.0, yaw_rad=0.0, speed_mps=1.0)
    standing = PlantState.from_vector(state)
    for _ in range(40):  # 400 m at a crawl: no readings, only the drift
        estimator.update(standing, 1.0, 0.05, 10.0)
    after = estimator.estimate
    assert after.high - after.low > before.high - before.low
    assert abs(after.mean - before.mean) < 0.1


def test_less_grip_tightens_at_once_and_more_grip_waits_for_the_hold() -> None:
    estimator = _estimator(hold_s=4.0)
    snow = FrictionEstimate(mean=0.2, low=0.16, high=0.24, cautious=0.19)
    vague = FrictionEstimate(mean=0.62, low=0.07, high=1.18, cautious=0.33)
    estimator.estimate = snow
    assert estimator.fuse(0.8, 0.0) == 0.19  # at once, to the cautious estimate
    estimator.estimate = vague
    assert estimator.fuse(0.8, 3.9) == 0.19  # held
    assert estimator.fuse(0.8, 4.05) == 0.8  # released after the hold
    dry = FrictionEstimate(mean=0.7, low=0.55, high=0.9, cautious=0.65)
    estimator.estimate = dry
    assert estimator.fuse(0.2, 5.0) == 0.2  # more grip must hold first
    assert estimator.fuse(0.2, 8.0) == 0.2
    assert estimator.fuse(0.2, 9.1) == 0.55  # the least grip the tyres showed


def test_without_the_safeguard_more_grip_applies_at_once() -> None:
    estimator = _estimator(hold_s=0.0)
    estimator.estimate = FrictionEstimate(mean=0.2, low=0.16, high=0.24, cautious=0.19)
    assert estimator.fuse(0.8, 0.0) == 0.19
    estimator.estimate = FrictionEstimate(mean=0.62, low=0.07, high=1.18, cautious=0.33)
    assert estimator.fuse(0.8, 0.05) == 0.8


@pytest.mark.parametrize(
    "changes",
    [
        {"confidence": 1.0},
        {"model_error": 0.0},
        {"imu_noise_mps2": -0.1},
        {"min_force": 1.5},
        {"enabled": "yes"},
        {"drift_per_sqrt_m": 0.0},
    ],
)
def test_bad_settings_are_named(changes: dict[str, object]) -> None:
    name = next(iter(changes))
    with pytest.raises(ConfigError, match=name):
        FrictionEstimateConfig(**changes)  # type: ignore[arg-type]


def _snow_read_as_dry(estimate: bool) -> VlmCaseConfig:
    """CASE-MPC with a surrogate that reads every snowy road dry (the friction study's)."""
    base = VlmCaseConfig()
    base = replace(base, controller=replace(base.controller, name="case-mpc"))
    arm = friction.Arm.WRONG_WITH_ESTIMATE if estimate else friction.Arm.WRONG
    return arm.config(base, friction.Case.SNOW_AS_DRY)


def _log(spec_args: tuple[str, str, float], config: VlmCaseConfig) -> tuple[str, RunLog]:
    record = execute_run(RunSpec(paper_spec(*spec_args), config, 0))
    assert isinstance(record, RunRecord), record
    table = pq.read_table(io.BytesIO(record.log_parquet))
    log = {name: table.column(name).to_numpy() for name in table.column_names}
    return str(record.summary["outcome"]), log


def test_in_the_loop_the_tyres_overrule_a_camera_that_reads_snow_as_dry() -> None:
    outcome_off, log_off = _log(("town03", "N3", 60.0), _snow_read_as_dry(False))
    assert outcome_off != "success"
    assert np.all(np.isnan(log_off["mu_estimate"]))
    assert np.array_equal(log_off["mu_loop"], log_off["mu_context"])
    outcome_on, log_on = _log(("town03", "N3", 60.0), _snow_read_as_dry(True))
    assert outcome_on == "success"
    later = log_on["s_m"] > log_on["s_m"][0] + 50.0
    assert np.all(log_on["mu_context"][later] == 0.8)
    assert np.all(log_on["mu_loop"][later] < 0.3)


def test_in_the_loop_a_right_context_is_left_alone() -> None:
    base = VlmCaseConfig()
    context = replace(
        base.context,
        backend="oracle",
        friction_estimate=replace(base.context.friction_estimate, enabled=True),
    )
    config = replace(base, context=context, controller=replace(base.controller, name="case-mpc"))
    outcome, log = _log(("town04", "N1", 90.0), config)
    assert outcome == "success"
    assert np.array_equal(log["mu_loop"], log["mu_context"])
    assert np.all(np.isfinite(log["mu_estimate"]))
