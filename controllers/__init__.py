"""softrigid.controllers: the paper's controllers and baselines as policies (see the open issues)."""
