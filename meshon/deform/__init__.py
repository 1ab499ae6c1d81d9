"""Step 4: elastic deformation through per-face Jacobians."""
