from tests.robots.franka_sim import franka_sim_host  # noqa: F401  (the session's franka-sim)
