"""Planning a cell: task order to IK, motions, timing and validation, on CAD or observed models."""
