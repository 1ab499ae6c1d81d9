"""Contact between accessory and base: barrier potentials, continuous collision detection, safe steps (ipctk)."""
