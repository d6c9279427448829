"""The 3-D view of a cell and its plan: one self-contained HTML file (docs/view.md)."""
