"""Paths of point h: a smooth curve through waypoints, timed within the robot's limits.

Modules, each one step of that:
    waypoints    -- the points a user hands in (a CSV or YAML file, or a
                    topic's poses): read, checked, and held to what their
                    timing may cost, before anything is allocated.
    curve        -- untimed points as a C2 curve r(s) parameterised by arc
                    length, each corner rounded by a spiral.
    timing       -- the curve timed from rest to rest within the robot's
                    limits (toppra), timed points followed as given, and
                    the timed path of a file or of reference_trajectory's
                    parameters.
    reference    -- paths received one after another, each replacing the
                    one before while it is followed (the ``path`` topic).
    feasibility  -- what a published reference asks of the limits, on h's
                    path and of a base that follows it exactly.

Every path holds its first point (at rest) before t = 0 and its last point
(at rest) after its duration.
"""
