"""Stand-alone MAVLink tools: a camera component for real SITLs, the frame fuzzer."""
