"""Algorithm core of unicycle_control: numpy only, no rclpy, no matplotlib.

Modules:
    numeric      -- the few operations whose float and numpy spellings differ:
                    every equation is written once, over floats (one run)
                    and arrays (one run per element) alike.
    saturation   -- the saturation functions S(x): ``tanh`` and ``sinatan``.
    limits       -- velocity and acceleration limits (plants and output stage).
    model        -- robot parameters (theta, offset a, limits) and the plants.
    trajectory   -- reference trajectories with analytic derivatives.
    kinematic    -- the kinematic controller (paper eq. 7).
    laws         -- the tracking laws beside eq. 7: Kanayama et al. (1990) and
                    Regulated Pure Pursuit (Nav2's default).
    compensator  -- the dynamic compensator (eq. 10/11) and adaptive law (eq. 13).
    noise        -- seeded measurement noise of the reference model.
    metrics      -- performance indexes on the distance error.
    simulation   -- the closed loop of the paper's Cases I, II and III.
    geometry     -- pose helpers (B <-> h, quaternions) and stamp conversions.
    timing       -- the real-time loop's step decimation and timing statistics.
    path         -- waypoint paths of h, timed within the robot's limits.
    predictor    -- the velocity predicted over the odometry's measurement delay.
    physics      -- a differential-drive base simulated with MuJoCo.
    identification -- theta of a base from its commands and measured velocities,
                      and whether dynamic compensation helps it.
"""
