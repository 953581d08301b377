"""almansi: soft elastic particles in viscous shear flow (2D, monolithic ALE FEM)."""
__version__ = "0.1.0"
