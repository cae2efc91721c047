"""The simulated world: table, Panda, cameras."""
