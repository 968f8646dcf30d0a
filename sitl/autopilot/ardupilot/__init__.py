"""ArduCopter's control path, estimate and boot, as the ardupilot flavour flies them."""
