"""The experiments' figures (matplotlib, Agg): one module per experiment, PNG files only."""
