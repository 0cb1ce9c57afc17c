"""Analysis of runs: figures (matplotlib) and, from bags, the indexes."""
