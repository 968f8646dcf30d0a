"""One flight's conversation with the autopilot: link, telemetry, commands, modes, clock, hold, flight sequences."""
