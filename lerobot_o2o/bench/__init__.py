"""The benchmark: one cell (task x method x seed) per command, and the aggregation into the paper's table."""
