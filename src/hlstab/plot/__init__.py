"""Charts of hlstab results. Imports :mod:`hlstab.results`, never the physics."""
