"""Analysis of the loops: characteristic roots, delay margin, measured and certified decay, comparison."""
