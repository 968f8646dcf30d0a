"""The Rerun recording (.rrd) of a plan and its flights: the scene, the flights, their look, the viewer."""
