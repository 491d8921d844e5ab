"""Training protocols, the stand-in world, and the process pool episodes run in."""
