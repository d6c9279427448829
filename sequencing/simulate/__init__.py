"""Generators of example and benchmark data: rule demonstrators, generated parts, synthetic
plates, the Boltzmann demonstrator. The library never imports them."""
