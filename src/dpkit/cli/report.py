"""dpkit report RESULT [RESULT...] --out DIR"""

from __future__ import annotations

from dpkit.report.report import ReportConfig, write_report

Config = ReportConfig
POSITIONAL = "results"
USAGE = "RESULT_DIR [RESULT_DIR...] --out DIR [--title TEXT] [--scores SCORE_DIR ...] [--overwrite] [--self_contained]"


def run(cfg: ReportConfig) -> int:
    r = write_report(cfg)
    print(f"report of {len(r['policies'])} policies: {r['html']} (and {r['markdown']})")
    return 0
