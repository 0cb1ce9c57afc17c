"""Helpers of the real-robot tests: live node processes and a probe node in
the test process (real DDS, no mocks), and small node scripts run as their
own processes (e.g. inside a network namespace)."""
