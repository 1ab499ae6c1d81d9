"""Contact potentials beyond the paper's vertex-face barrier (ipctk)."""
