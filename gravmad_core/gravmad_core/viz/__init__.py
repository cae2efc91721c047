"""Pictures of the method's intermediate results (`gravmad viz ...`), headless, as PNG:
keyposes.plot_keypose_timeline and gravmap.plot_gravmap. Submodules are imported on use,
so that the command line starts without matplotlib and torch."""
