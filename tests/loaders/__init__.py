"""The crews' tools' file readers, emulated from their sources as test harness (not product code): what each keeps
of a file we write. Each module names the file and function it mirrors."""
