"""One module per CLI command (see :mod:`resilient_dsc.cli` for the contract)."""
