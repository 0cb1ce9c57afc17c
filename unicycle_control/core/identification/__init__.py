"""Identification of theta from recorded commands and measured velocities.

The dynamic model of reference [16] is linear in theta::

    u_ref = theta1 u' - theta3 w^2 + theta4 u
    w_ref = theta2 w' + theta5 u w + theta6 w

and the line of work of [16] identifies it by least squares from an
excitation run: the commands the base received (cmd_vel) and the velocities
it measured (odometry twist).

Modules, each one step of that:
    record          -- the data: commands and velocities on one time grid
                       (:class:`Record`), from stamped messages or an offline run.
    regression      -- the least-squares fit: the exact discretisation, the
                       filter, the periods on a limit left out, the
                       unresolved lag of a fast base, the standard errors.
    delay           -- the velocities' measurement delay: taken out, or estimated.
    lag             -- the lags fitted again at the odometry's own rate (output
                       error, sample by sample within each held command).
    validation      -- the fitted model replayed on held-out data (VAF).
    fit             -- :func:`identify`: the checks, the delay, the fit and its
                       validation, in one :class:`Identification`.
    recommendation  -- the compensation policy: whether dynamic_compensator
                       helps the identified base, and its projection box.

The public names of the modules are importable from this package too.
"""
from .record import IdentificationError, Record, hold_average, record_at_odometry_rate, record_from_simulation, resample
from .regression import (COND_MAX, LIMIT_MARGIN, MIN_PERIODS, REL_STD_MAX, UNRESOLVED_LAG, LeastSquares, from_tustin,
                         least_squares, regressors, smooth)
from .delay import (DELAY_SIGNIFICANCE, DELAY_STEP, MAX_DELAY, DelayEstimate, delay_commands, delay_slope, delayed,
                    estimate_delay)
from .validation import held_out_vaf, replay, vaf
from .fit import MIN_DURATION, THETA_NAMES, Identification, identify
from .recommendation import (BOUND_REL, BOUND_STDS, GAIN_REL, GAIN_STDS, LEAD_SHARE, Recommendation,
                             compensator_start, projection_box, recommend)

__all__ = [
    "IdentificationError", "Record", "hold_average", "record_at_odometry_rate", "record_from_simulation", "resample",
    "COND_MAX", "LIMIT_MARGIN", "MIN_PERIODS", "REL_STD_MAX", "UNRESOLVED_LAG", "LeastSquares", "from_tustin",
    "least_squares", "regressors", "smooth",
    "DELAY_SIGNIFICANCE", "DELAY_STEP", "MAX_DELAY", "DelayEstimate", "delay_commands", "delay_slope", "delayed",
    "estimate_delay",
    "held_out_vaf", "replay", "vaf",
    "MIN_DURATION", "THETA_NAMES", "Identification", "identify",
    "BOUND_REL", "BOUND_STDS", "GAIN_REL", "GAIN_STDS", "LEAD_SHARE", "Recommendation", "compensator_start",
    "projection_box", "recommend",
]
