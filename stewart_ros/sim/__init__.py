"""The simulation loop without ROS: the simulated platform (simulation.py), the computed-torque
controller (controller.py), the two in one process (closed_loop.py) and the Python API (api.py)."""
