"""softrigid.experiments: the ``softrigid`` command line and the paper's experiments."""
