"""Running scenarios: scenario files and their loading, the one loop, the Rerun recorder, inspect, view, the loop's benches."""
