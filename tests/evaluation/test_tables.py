"""The paper's tables: means over examples, best in bold, n/c with its reason, failures marked."""

import pandas as pd

from evaluation.tables import paper_tables


def test_missing_weights_are_not_computed_in_the_tables(tmp_path):
    rows = []
    for method, faces in (("ours", 0), ("best_icp", 12), ("best_fgr", 30)):
        rows.append({"example": "a", "method": method, "status": "ok", "intersecting_faces": faces,
                     "max_penetration": faces / 1000, "clip_score": None, "clip_iqa": 0.5 + faces / 100,
                     "vqa_score": None, "semantic_notes": "clip_score: not computed: no weights for X; "
                     "vqa_score: not computed: disabled in config", "seconds": 1.0})
    rows.append({**rows[0], "method": "step2", "status": "failed: ValueError: boom"})
    text = paper_tables(pd.DataFrame(rows), {"ablation": "leave_one_out"})
    baselines = text.split("## Alignment baselines")[1].split("##")[0]
    assert "| CLIP (↑) | n/c¹ | n/c¹ | n/c¹ |" in baselines
    assert "| Intersecting faces (↓) | 12 | 30 | **0** |" in baselines
    assert "| CLIP-IQA (↑) | 0.62 | **0.8** | 0.5 |" in baselines
    assert "no weights for X" in text and "disabled in config" in text
    assert "failed²" in text.split("## Ablation study")[1] and "ValueError: boom" in text
    assert "| Examples (n) | 1 | 1 | 1 |" in baselines  # the means' sample size
