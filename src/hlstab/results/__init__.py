"""Result kinds (what a computation returns and what a file is read back into), HDF5
reading and writing, and provenance."""
