"""The figures of `fit passive` (`fit_figures`: features used per level, the paper's figure; the subsets'
posterior; the pooled profiles) and of `fit recover passive` (`recovery_figures`, `rt_figure`).
matplotlib is imported inside, on the Agg backend: building the CLI's parser must not load it.
"""

from __future__ import annotations

from pathlib import Path


def fit_figures(result, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    written = []
    levels = [lv for lv in result.levels if lv.heuristics]
    # The paper's figure: features used per level, participants beside the heuristics.
    if levels:
        fig, ax = plt.subplots(figsize=(7.5, 4))
        names = ["participants"] + [h.name for h in levels[0].heuristics]
        width = 0.8 / len(names)
        x = np.arange(len(levels))
        for k, name in enumerate(names):
            if k == 0:
                mean = [lv.participant_features_mean for lv in levels]
                sd = [lv.participant_features_sd for lv in levels]
            else:
                mean = [lv.heuristics[k - 1].features_used_mean for lv in levels]
                sd = [lv.heuristics[k - 1].features_used_sd for lv in levels]
            pos = x - 0.4 + width * (k + 0.5)
            ax.bar(pos, mean, width, yerr=sd, capsize=3, label=name, color=f"C{k}")
            if k:
                lo = [lv.heuristics[k - 1].features_used_interval[0] for lv in levels]
                hi = [lv.heuristics[k - 1].features_used_interval[1] for lv in levels]
                ax.vlines(pos + width * 0.3, lo, hi, colors="k", linewidth=2.5, alpha=0.5)
        ax.set_xticks(x, [f"{lv.level}\n({lv.deadline_ms:g} ms, n={len(lv.participants)})" for lv in levels])
        ax.set_ylabel("features used (mean ± s.d. over participants)")
        ax.set_ylim(0, result.model.n_cues + 0.5)
        ax.set_title(
            "Features used: participants (best cue subset) and fitted heuristics\n"
            "grey bar: range over λ of equal likelihood",
            fontsize=9,
        )
        ax.legend(fontsize=8, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.2))
        fig.tight_layout()
        fig.savefig(out / "features_used.png", dpi=120)
        plt.close(fig)
        written.append(out / "features_used.png")
    # Enumeration: mean posterior probability of each cue subset per level, with its information value.
    if result.levels:
        subsets = result.groups[0].subsets
        labels = ["+".join(c[:3] for c in s.cues) or "∅" for s in subsets]
        fig, axes = plt.subplots(
            len(result.levels) + 1, 1, figsize=(9, 1.8 * (len(result.levels) + 1)), sharex=True
        )
        axes = np.atleast_1d(axes)
        axes[0].bar(range(len(subsets)), [s.info_bits for s in subsets], color="grey")
        axes[0].set_ylabel("I(Y; X_S)\n[bits]", fontsize=8)
        for ax, lv in zip(axes[1:], result.levels, strict=True):
            post = np.array([s.posterior for s in lv.pooled_subsets])
            ax.bar(range(len(subsets)), post, color=["C3" if p == post.max() else "C0" for p in post])
            ax.set_ylabel(f"{lv.level}\nP(model)", fontsize=8)
            ax.set_ylim(0, 1)
        axes[-1].set_xticks(range(len(subsets)), labels, rotation=60, fontsize=7)
        axes[0].set_title(
            "Decision-model enumeration: posterior probability of one subset for all participants of a level",
            fontsize=9,
        )
        fig.tight_layout()
        fig.savefig(out / "enumeration.png", dpi=120)
        plt.close(fig)
        written.append(out / "enumeration.png")
    if levels:
        fig, axes = plt.subplots(1, len(levels), figsize=(4 * len(levels), 3.2), squeeze=False)
        for ax, lv in zip(axes[0], levels, strict=True):
            fs = [f for f in result.groups if f.level == lv.level]
            t_s = lv.deadline_ms / 1000.0
            lam = -t_s * np.log(result.gammas)
            for i, h in enumerate(fs[0].heuristics):
                total = sum(f.heuristics[i].profile for f in fs)
                ax.plot(lam, total - total.max(), label=h.name, color=f"C{i + 1}")
            ax.axhline(-1.92, color="k", linestyle=":", linewidth=1)
            ax.set_xscale("symlog", linthresh=1e-2)
            ax.set_xlim(left=0)
            ax.set_title(f"{lv.level} ({lv.deadline_ms:g} ms)", fontsize=9)
            ax.set_xlabel("λ [s]")
            ax.set_ylabel("ln L - max (pooled)")
            ax.set_ylim(bottom=max(-30, ax.get_ylim()[0]))
        axes[0][0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "profile.png", dpi=120)
        plt.close(fig)
        written.append(out / "profile.png")
    return written


def rt_figure(out: Path, truth_rows: list[dict], rt: dict) -> Path:
    """λ from choices and response times against true, and the heuristic's confusion matrix."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h = rt["heuristic_agents"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for i, name in enumerate(h["confusion"]["rows"]):
        sel = [t for t in truth_rows if t["heuristic"] == name and "rt_lambda_fit_s" in t]
        axes[0].plot([t["lambda_s"] for t in sel], [t["rt_lambda_fit_s"] for t in sel], "o", ms=4,
                     color=f"C{i + 1}", label=name)  # fmt: skip
    lims = [0, max([t["lambda_s"] for t in truth_rows] + [t.get("rt_lambda_fit_s", 0) for t in truth_rows])]
    axes[0].plot(lims, lims, "k:", linewidth=1)
    lam = h["parameters"]["lambda_s"]
    axes[0].set_title(f"λ from choices + response times: r = {lam['pearson_r']:.2f}", fontsize=9)
    axes[0].set_xlabel("true λ [s]", fontsize=8)
    axes[0].set_ylabel("recovered λ [s]", fontsize=8)
    axes[0].legend(fontsize=7)
    c = h["confusion"]
    _heatmap(axes[1], c["counts"], c["rows"], c["cols"],
             f"heuristic, joint max. likelihood (diagonal {h['diagonal_fraction']:.0%};\n"
             f"{h['n_reading_one_feature_everywhere']} agents read one feature everywhere)")  # fmt: skip
    fig.tight_layout()
    fig.savefig(out / "recovery_rt.png", dpi=120)
    plt.close(fig)
    return out / "recovery_rt.png"


def _heatmap(ax, counts, rows, cols, title):
    import numpy as np

    m = np.asarray(counts)
    ax.imshow(m, cmap="Blues")
    for (i, j), v in np.ndenumerate(m):
        if v:
            ax.text(j, i, str(v), ha="center", va="center", fontsize=7, color="k" if v < m.max() / 2 else "w")
    ax.set_xticks(range(len(cols)), cols, rotation=60, fontsize=7, ha="right")
    ax.set_yticks(range(len(rows)), rows, fontsize=7)
    ax.set_xlabel("recovered", fontsize=8)
    ax.set_ylabel("generating", fontsize=8)
    ax.set_title(title, fontsize=9)


def recovery_figures(out: Path, rows: list, summary: dict) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    written = []
    h = summary.get("heuristic_agents")
    if h and rows:
        fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
        colours = {n: f"C{i + 1}" for i, n in enumerate(h["confusion"]["rows"])}
        for name, c in colours.items():
            sel = [r for r in rows if r[1] == name]
            if not sel:
                continue
            g_true = np.array([r[3] for r in sel])
            g_fit = np.array([r[6] for r in sel])
            lo, hi = np.array([r[7] for r in sel]), np.array([r[8] for r in sel])
            axes[0].errorbar(
                g_true,
                g_fit,
                yerr=[g_fit - lo, hi - g_fit],
                fmt="o",
                ms=4,
                color=c,
                alpha=0.6,
                elinewidth=1,
                label=name,
            )
            axes[1].plot([r[5] for r in sel], [r[10] for r in sel], "o", ms=4, color=c, label=name)
            axes[2].plot([r[11] for r in sel], [r[12] for r in sel], "o", ms=4, color=c, label=name)
        p = h["parameters"]
        for ax, key, label in (
            (axes[0], "gamma", "γ = exp(-λ/t_T) (bar: identified interval)"),
            (axes[1], "lapse", "lapse rate ε"),
            (axes[2], "features_used_mean", "features used (mean per agent)"),
        ):
            lims = [min(ax.get_xlim()[0], ax.get_ylim()[0]), max(ax.get_xlim()[1], ax.get_ylim()[1])]
            ax.plot(lims, lims, "k:", linewidth=1)
            ax.set_xlabel(f"true {label}", fontsize=8)
            ax.set_ylabel("recovered", fontsize=8)
            ax.set_title(f"r = {p[key]['pearson_r']:.2f}, bias = {p[key]['bias']:+.3f}", fontsize=9)
        axes[0].legend(fontsize=7)
        fig.suptitle(f"Passive heuristic agents (n = {h['n']}): recovered against true", fontsize=10)
        fig.tight_layout()
        fig.savefig(out / "recovery_heuristic.png", dpi=120)
        plt.close(fig)
        written.append(out / "recovery_heuristic.png")
    s = summary.get("subset_agents")
    if h or s:
        fig, axes = plt.subplots(1, 4, figsize=(18, 5.5), gridspec_kw={"width_ratios": [1, 1, 1, 2.2]})
        if h:
            c = h["confusion"]
            _heatmap(
                axes[0],
                c["counts"],
                c["rows"],
                c["cols"],
                f"heuristic, max. likelihood\n(diagonal {h['diagonal_fraction']:.0%}, "
                f"ties {h['tie_fraction']:.0%})",
            )
            c = h["confusion_evidence"]
            _heatmap(
                axes[1],
                c["counts"],
                c["rows"],
                c["cols"],
                f"heuristic, evidence (uniform γ)\n(diagonal {h['diagonal_fraction_evidence']:.0%})",
            )
        if s:
            c = s["size_confusion"]
            _heatmap(
                axes[2],
                c["counts"],
                c["labels"],
                c["labels"],
                f"cue-subset size (diagonal {s['size_diagonal_fraction']:.0%})",
            )
            c = s["confusion"]
            short = [
                lab if lab == "(none)" else "+".join(x[:3] for x in lab.split("+")) for lab in c["labels"]
            ]
            _heatmap(
                axes[3], c["counts"], short, short, f"cue subset (diagonal {s['diagonal_fraction']:.0%})"
            )
        fig.tight_layout()
        fig.savefig(out / "recovery_confusion.png", dpi=120)
        plt.close(fig)
        written.append(out / "recovery_confusion.png")
    return written
