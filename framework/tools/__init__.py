"""Commands built on the framework: one module per console script."""
