"""Paired significance of accuracy differences: two methods scored on the *same* test pairs.

The fold std of Table I mixes the difficulty of each fold's objects into every row, so it is a loose yardstick
for "A beats B". Here every test pair is a success (DTW-MT < 10) or not under each method; the pairs only one of
the two gets right decide, and McNemar's exact test (a two-sided binomial test of those discordant counts at
1/2, ``scipy.stats.binomtest``) says how surprising the split would be if neither method were better.

    dme report runs/a runs/b --out runs/merged       # the table.md ends with these comparisons
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from scipy.stats import binomtest

from dme.evaluation.run import ACCURACY_THRESHOLD, MethodResult

NN_BASELINES = ("lang-nn", "grid-nn", "lang-grid-nn")
TRAINED = ("sung2015", "dme-lmnn", "dme-no-pretrain", "dme-sda", "dme-no-multiseg", "dme")


@dataclass(frozen=True)
class PairedTest:
    first: str
    second: str
    pairs: int  # test pairs both methods predicted
    first_successes: int
    second_successes: int
    only_first: int  # pairs only the first method got within the threshold
    only_second: int
    p_value: float  # McNemar exact, two-sided

    def markdown_row(self, p_adjusted: float | None = None) -> str:
        diff = 100.0 * (self.first_successes - self.second_successes) / max(1, self.pairs)
        adj = "" if p_adjusted is None else f" {p_adjusted:.3f} |"
        return (
            f"| {self.first} vs {self.second} | {self.pairs} | {self.first_successes} / {self.second_successes} "
            f"| {diff:+.1f} | {self.only_first} / {self.only_second} | {self.p_value:.3f} |" + adj
        )


def holm(p_values: list[float]) -> list[float]:
    """Holm–Bonferroni adjusted p-values (same order): a table of several comparisons has more chances to show a
    small p by luck; an adjusted p < 0.05 keeps the family-wise error at 5 %."""
    order = sorted(range(len(p_values)), key=lambda i: p_values[i])
    out = [0.0] * len(p_values)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p_values) - rank) * p_values[i]))
        out[i] = running
    return out


def successes(m: MethodResult, threshold: float = ACCURACY_THRESHOLD) -> dict[tuple[int, object], bool]:
    """(fold, pair id) → whether the method's trajectory was within ``threshold`` DTW-MT of the target."""
    return {(int(p["fold"]), p["pair_id"]): float(p["dtw_mt"]) < threshold for p in m.predictions}


def paired_test(a: MethodResult, b: MethodResult, threshold: float = ACCURACY_THRESHOLD) -> PairedTest:
    sa, sb = successes(a, threshold), successes(b, threshold)
    keys = sorted(set(sa) & set(sb), key=str)
    only_a = sum(1 for k in keys if sa[k] and not sb[k])
    only_b = sum(1 for k in keys if sb[k] and not sa[k])
    n = only_a + only_b
    p = binomtest(only_a, n, 0.5).pvalue if n else 1.0
    return PairedTest(
        a.name, b.name, len(keys), sum(sa[k] for k in keys), sum(sb[k] for k in keys), only_a, only_b, float(p)
    )


def _present(methods: dict[str, MethodResult], names: Sequence[str], suffix: str) -> list[str]:
    return [n + suffix for n in names if n + suffix in methods and methods[n + suffix].predictions]


def default_comparisons(methods: dict[str, MethodResult]) -> list[PairedTest]:
    """Every trained method against the strongest nearest-neighbour baseline present (by mean accuracy), and the
    full model against each of its variants — the comparisons Table I's claims rest on; the same again among the
    ``+mbr`` (consensus-decoded) rows, and ``dme+mbr`` against ``dme``; a row with settings (``"dme+mbr
    train.pc_features=coarse"``) against the same method without them and against the strongest baseline of its
    decoding."""
    out: list[PairedTest] = []
    for suffix in ("", "+mbr"):  # argmax rows against argmax baselines; consensus-decoded rows against theirs
        baselines, trained = _present(methods, NN_BASELINES, suffix), _present(methods, TRAINED, suffix)
        if baselines:
            best = max(baselines, key=lambda n: methods[n].aggregate("accuracy")[0])
            out += [paired_test(methods[n], methods[best]) for n in trained]
        full = "dme" + suffix
        if full in trained:
            out += [paired_test(methods[full], methods[n]) for n in trained if n != full]
    if _present(methods, ("dme",), "") and _present(methods, ("dme",), "+mbr"):
        out.append(paired_test(methods["dme+mbr"], methods["dme"]))
    for name in sorted(n for n in methods if " " in n and methods[n].predictions):
        base = name.split(" ", 1)[0]
        suffix = "+mbr" if base.endswith("+mbr") else ""
        baselines = _present(methods, NN_BASELINES, suffix)
        if base in methods and methods[base].predictions:
            out.append(paired_test(methods[name], methods[base]))
        if baselines:
            best = max(baselines, key=lambda n: methods[n].aggregate("accuracy")[0])
            if best != base:  # "lang-nn model.language=minilm": its base may be the best baseline, compared above
                out.append(paired_test(methods[name], methods[best]))
    return out


def markdown_section(tests: list[PairedTest]) -> str:
    if not tests:
        return ""
    lines = [
        "",
        f"Paired comparisons on the same test pairs (success = DTW-MT < {ACCURACY_THRESHOLD:g}; McNemar exact test, "
        "two-sided):",
        "",
        "| comparison | pairs | successes | accuracy difference (points) | only first / only second | p "
        "| p, Holm-adjusted over the table |",
        "|---|---|---|---|---|---|---|",
    ]
    adjusted = holm([t.p_value for t in tests])
    return "\n".join(lines + [t.markdown_row(a) for t, a in zip(tests, adjusted, strict=True)]) + "\n"
