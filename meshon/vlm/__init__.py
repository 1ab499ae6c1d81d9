"""The paper's semantic initialization: VLM agents (Describer, View Scorer, Material Verifier), their backends and the scoring."""
