"""Measurements on top of the flows and the library: speed benchmarks and studies (results in docs/benchmarks/)."""
