# The grid `gripcell bench campaign` times: the short pick over seeds (it takes the first --runs of them)
name: scaling
scenario: short_pick.yaml
seeds: 1000
