"""Per-seed summaries the report scripts share (imported from scripts/, run from the repo root):
a rate as a percentage, and a mean over seeds with its 95% t-interval."""
import math
import statistics

T = {2: 12.706, 3: 4.303, 4: 3.182, 5: 2.776}  # t(0.975, n - 1), keyed by n seeds


def pct(x):
    return f"{100 * x:.1f}%"


def mean_ci(xs):
    """The mean of per-seed rates ± the half-width of its 95% t-interval (1.96 beyond 5)."""
    m = statistics.mean(xs)
    if len(xs) < 2:
        return pct(m)
    h = T.get(len(xs), 1.96) * statistics.stdev(xs) / math.sqrt(len(xs))
    return f"{100 * m:.1f}% ± {100 * h:.1f}"


def cell(xs):
    """mean_ci, then the per-seed rates."""
    return f"{mean_ci(xs)} ({', '.join(f'{100 * x:.1f}' for x in xs)})"
