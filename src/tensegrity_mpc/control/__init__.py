"""Controllers: the wavefront cost map, a generic MPPI, hybrid MPPI with turning
primitives, and the navigation cost."""
