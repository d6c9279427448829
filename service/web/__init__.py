"""The web pages: the review page (`review/`) and the 3-D cell view (`view3d/`)."""
