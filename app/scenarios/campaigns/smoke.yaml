# A quick grid for trying the engine: the default pick with two force sources and two seeds (4 runs)
name: smoke
scenario: pick-and-place
force_sources: [oracle, origripnet]
seeds: 2
