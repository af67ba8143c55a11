"""`python -m lerobot_modem.policy.kernels`: build the fused planner kernels ahead of time."""

from lerobot_modem.policy.kernels import _name, available

if __name__ == "__main__":
    print(f"fused planner kernels: {'built and loaded' if available() else 'NOT available'} ({_name()})")
