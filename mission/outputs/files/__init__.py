"""One module per file format the crews' tools read; ``mission.outputs.export`` is their registry."""
