"""Shared by the evaluation scripts: the composed default config and the result table."""

from pathlib import Path

import pandas as pd
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

REPO = Path(__file__).resolve().parent.parent


def load_config(overrides: list[str]) -> dict:
    """``conf/compose.yaml`` with progress bars off and ``overrides`` applied, as a plain dict."""
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return OmegaConf.to_container(compose("compose", overrides=["progress=false", *overrides]), resolve=True)


def write_table(rows: list[dict], path: Path) -> pd.DataFrame:
    """Print the rows as a table and write them as CSV."""
    table = pd.DataFrame(rows)
    print(table.to_string(index=False))  # noqa: T201
    path.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(path, index=False)
    return table
