"""Reading and writing meshes, examples and artifacts."""
