"""The `cellseq` command line: one module per command group, registered by `app`."""
