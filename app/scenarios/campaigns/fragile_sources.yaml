# The fragile suite with every force source, three seeds each: 81 runs (gripcell campaign app/scenarios/campaigns/fragile_sources.yaml)
name: fragile-sources
scenario: fragile
objects: [set:fragile]
force_sources: [oracle, origripnet, open-loop]
seeds: 3
