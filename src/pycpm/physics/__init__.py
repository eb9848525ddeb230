"""Physics of the CPM time step: density, walls, free surface, PPE (Eqs. 3-13, 21)."""
