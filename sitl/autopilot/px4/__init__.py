"""PX4's control path and estimate, as the px4 flavour flies them."""
