"""The offboard / GUIDED setpoint stream: sampled setpoints, their sources, feedback and feedforward, limits."""
