"""The ``selfassess`` command line (click)."""
