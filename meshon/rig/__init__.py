"""Rigged glTF scenes: the fitted accessories written into the base's document, bound to its skeleton."""
