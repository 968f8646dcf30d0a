"""The built-in autopilot: state, modes, arming, commands, parameters, failsafes, camera; each flavour's own control path under px4/ and ardupilot/."""
