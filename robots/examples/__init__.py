"""Generators of the example cells, parts and clutter scenes. The library never imports them."""
