"""Core types every layer shares: poses and rotations, frames, the problem, the stage contract, errors."""
