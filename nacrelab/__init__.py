"""NacreLab: DEM simulation of brick-and-mortar composites as a lab service."""
