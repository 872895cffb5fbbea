"""Runs over many pairs: finding them in folder trees (`pairs`), what a pair writes besides
its disparity (`outputs`), one batch run's work (`batch`), shards over machines (`shards`),
the manifest of outcomes (`manifest`) and Ray clusters (`distributed`)."""
