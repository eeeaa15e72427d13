"""Force estimation in the cell: data collection, the OriGripNet campaign and its report, the shipped weights, latency."""
