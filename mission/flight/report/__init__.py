"""The flight log and the flight report read from it."""
