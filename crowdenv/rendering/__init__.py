"""Drawing beside the simulation: the simulator never imports this package."""
