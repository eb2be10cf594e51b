"""``lrprl-report``: runs.csv, statistics, faithfulness and the paper's figures. See conf/report.yaml."""

from __future__ import annotations

import hydra

from lrprl.analysis.collect import reportable
from lrprl.apps import one_line_errors, register
from lrprl.apps.schemas import ReportConfig, report_dir
from lrprl.apps.train import CONF_DIR
from lrprl.runs.checks import check_keys
from lrprl.runs.run import check_output_dir, plain_config

register()


@hydra.main(version_base="1.3", config_path=CONF_DIR, config_name="report")
def main(cfg) -> None:
    with one_line_errors("lrprl-report", (ValueError, FileNotFoundError)):  # before numpy, scipy, matplotlib
        check_keys(plain_config(cfg), ReportConfig)
        out = check_output_dir(report_dir(cfg.out, cfg.sweeps), "out")
        reportable(list(cfg.sweeps), cfg.alpha)
    from lrprl.analysis.report import report

    with one_line_errors("lrprl-report", (ValueError, FileNotFoundError)):
        full = report(
            list(cfg.sweeps),
            out,
            cfg.relevance,
            cfg.test.name,
            cfg.correction.name,
            cfg.alpha,
            cfg.faithfulness,
        )
    for tag, section in full.items():
        if tag.startswith("test_time_faithfulness"):
            print(f"{tag}: {len(section['agents'])} agent(s), section in report.md")
            continue
        if tag.endswith("_adaptation"):
            _print_adaptation(tag, section)
            continue
        settings = section["summary"]["settings"]
        print(f"{tag}: {len(settings)} settings, {len(section['problems'])} runs failed/missing")
        for kind, f in section["faithfulness"].items():
            print(
                f"  faithfulness ({kind}): Spearman {f['spearman']:.3f} [{f['ci_low']:.3f}, {f['ci_high']:.3f}], n={f['n']}"
            )
    print(f"report: {out / 'report.md'}")


def _print_adaptation(tag: str, summary: dict) -> None:
    print(f"{tag}: {len(summary['joints'])} broken joints")
    for joint, s in summary["joints"].items():
        r = s["recovery"]
        print(f"  {joint}: recovery {r['mean']:.3f} [{r['ci_low']:.3f}, {r['ci_high']:.3f}], n={r['n']}")
    f = summary["faithfulness"]
    if "spearman" in f:
        print(
            f"  faithfulness (faults): Spearman {f['spearman']:.3f} [{f['ci_low']:.3f}, {f['ci_high']:.3f}], n={f['n']}"
        )


if __name__ == "__main__":
    main()
