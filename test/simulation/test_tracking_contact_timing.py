"""The TVLQR follows the contact state the simulator reports (simulation/tracking.py),
not the plan's mode schedule: a touchdown later or earlier than planned."""

from pathlib import Path

import numpy as np
import pytest

from erm_planner.planner import PlanRequest
from erm_planner.simulation.simulator import ContactReport, replay
from erm_planner.simulation.terrain import Terrain
from erm_planner.simulation.tracking import MODE_NONE, TrackingGains, tvlqr
from erm_planner.terrain_profile import TerrainProfile
from support.robot_registry import registry_restored

LEG = str(Path(__file__).resolve().parents[2] / "config" / "robots" / "leg.yaml")


@pytest.fixture(scope="module")
def leg_step(planner):
    """The leg's step at 31 knots (its scenario's horizon, twice the knots); the leg is
    unregistered after the module."""
    with registry_restored():
        plan = planner.plan(PlanRequest(model=LEG, method="reference", knots=31))
        assert plan.success
        yield plan


def landing_step(dz: float) -> Terrain:
    """Flat ground at 0 under the stance foot (x = -0.15) and at ``dz`` under the landing
    spot (x = +0.15), a smooth step between."""
    return Terrain.from_profile(TerrainProfile.from_dict({
        "x": [-0.5, -0.05, 0.05, 0.5], "height_mean": [0.0, 0.0, dz, dz],
        "height_sigma": 0.0, "friction_mean": 1.0, "friction_sigma": 0.0}))


@pytest.mark.heavy
def test_late_touchdown_keeps_flight_gains_until_the_foot_is_down(leg_step):
    """The landing spot 1 cm low: the foot comes down after the plan's touchdown. While
    the simulator reports it in the air past that knot, the controller's gains are a
    flight interval's, the first stance gains are used only once a force is reported,
    and the leg reaches its goal."""
    plan = leg_step
    gains = tvlqr(plan)
    planned = gains.modes[:, 0] != MODE_NONE
    touchdown = int(np.flatnonzero(~planned[:-1] & planned[1:])[0]) + 1
    used = []

    class Logged(TrackingGains):
        def control(self, k, t, q, v, contact=None):
            used.append((int(k), self.knot_in_contact_state(min(int(k), self.K.shape[0] - 1),
                                                            contact), contact))
            return super().control(k, t, q, v, contact)

    h = float(plan.time[1] - plan.time[0])
    logged = Logged(**{name: getattr(gains, name) for name in gains.__dataclass_fields__})
    result = replay(plan, landing_step(-0.01), dt=h / 4, controller=logged)
    # reports of the foot in the air from a planned stance interval past the touchdown's
    late = [(k, j) for k, j, c in used if c is not None and c.interval > touchdown
            and c.normal_force[0] <= gains.contact_force and planned[c.interval]]
    assert late, "the touchdown was not late"
    assert all(not planned[j] for _, j in late)          # flight gains while in the air
    assert result.outcome == "reached", result.summary()


@pytest.mark.heavy
def test_early_touchdown_the_fixed_schedule_folds_the_leg(leg_step):
    """Ground at +2 cm: the foot starts pressed into it and lands early. Tracking the
    planned mode schedule drives the knee past its limit; following the reported
    contacts reaches the goal."""
    plan = leg_step
    h = float(plan.time[1] - plan.time[0])
    terrain = Terrain(friction=1.0, height=0.02)
    fixed = replay(plan, terrain, dt=h / 4, controller=tvlqr(plan, switching=False))
    switching = replay(plan, terrain, dt=h / 4, controller="tvlqr")
    assert fixed.outcome == "joint_limit", fixed.summary()
    assert switching.outcome == "reached", switching.summary()


def test_knot_in_contact_state():
    """On schedule the knot is k; a report of no force where the plan has a contact
    gives the nearest flight interval, a force where the plan has none the nearest
    stance interval."""
    modes = np.array([[1], [1], [0], [0], [1], [1], [1]])
    n = modes.shape[0]
    gains = TrackingGains(model="x", time=np.arange(n + 1.0), K=np.zeros((n, 1, 2)),
                          modes=modes, x_ref=np.zeros((n + 1, 2)), u_ref=np.zeros((n, 1)),
                          u_lower=-np.ones(1), u_upper=np.ones(1), contact_force=0.5)
    air, ground = np.array([0.0]), np.array([3.0])
    assert gains.knot_in_contact_state(4, None) == 4
    assert gains.knot_in_contact_state(4, ContactReport(3, air)) == 4     # on schedule
    # the interval the plan lands in is on schedule either way
    assert gains.knot_in_contact_state(5, ContactReport(4, air)) == 5
    assert gains.knot_in_contact_state(6, ContactReport(5, air)) == 3     # late: flight
    assert gains.knot_in_contact_state(3, ContactReport(2, ground)) == 3
    assert gains.knot_in_contact_state(3, ContactReport(3, ground)) == 4  # early: stance
    gains.switching = False
    assert gains.knot_in_contact_state(6, ContactReport(5, air)) == 6


@pytest.mark.heavy
def test_receding_horizon_options_are_checked(leg_step):
    from erm_planner.simulation.mpc import RecedingHorizon

    with pytest.raises(ValueError, match="between"):
        RecedingHorizon(leg_step, between="pid")
    with pytest.raises(ValueError, match="fallback"):
        RecedingHorizon(leg_step, fallback="pid")
