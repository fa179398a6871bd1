"""Pieces shared by the package's parts: errors, atomic files, data paths, safe config reading."""
