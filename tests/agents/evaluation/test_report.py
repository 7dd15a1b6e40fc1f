"""The evaluation figure: readable names, success intervals, paired counts, a zoomed success axis."""

import io
import itertools
import struct

import numpy as np
import pytest

from agents.evaluation.report import (
    LABELS,
    learned_vs_hand_coded,
    make_figure,
    paired_with_baseline,
    success_axis_start,
)
from agents.evaluation.rollouts import Episode, summarise


def episode(seed: int, success: bool, margin: float) -> Episode:
    return Episode(
        seed=seed,
        success=success,
        end_reason="reached the goal" if success else "joint limit",
        steps=10,
        episode_return=1.0,
        joint_margin=margin,
        min_joint_margin=margin / 2,
        max_bound_usage=0.5,
        violations=0,
        final_position_error=0.0,
        final_orientation_error=0.0,
        free_axes=("x",),
        path_points=np.zeros((2, 3)),
        task_frame=np.eye(3),
        margins=np.full(10, margin),
    )


def synthetic(outcomes: dict[str, str]) -> dict[str, list[Episode]]:
    """Per policy one character per task: ``1`` success, ``0`` failure."""
    rng = np.random.default_rng(0)
    return {
        name: [episode(10_000_000 + k, c == "1", float(rng.uniform(0.05, 0.4))) for k, c in enumerate(text)]
        for name, text in outcomes.items()
    }


RESULTS = synthetic(
    {
        "zero": "1111111111111111110000000",
        "baseline": "1111111111111111111111000",
        "lookahead": "1111111111111111111101110",
        "ppo": "1111111111111111111111111",
    }
)


def test_the_success_axis_starts_a_little_below_the_lowest_interval():
    assert success_axis_start([0.95, 0.97]) == pytest.approx(0.94)  # at least 0.01 below
    assert success_axis_start([0.6]) == pytest.approx(0.56)  # 10 % of the way to 1
    assert success_axis_start([0.0, 0.5]) == 0.0


def test_the_figure_is_a_png_with_intervals_paired_counts_and_names_that_do_not_overlap():
    summary = {name: summarise(episodes) for name, episodes in RESULTS.items()}
    fig = make_figure(summary, RESULTS)
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    data = buffer.getvalue()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", data[16:24])
    assert width >= 800 and height >= 500

    ax_rate, ax_pair = fig.axes[0], fig.axes[1]
    names = [tick.get_text().replace("\n", " ") for tick in ax_rate.get_yticklabels()]
    assert names == [LABELS[n] for n in RESULTS]  # one row per policy, top down in report order
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    for ax in fig.axes:
        boxes = [t.get_window_extent(renderer) for t in ax.get_yticklabels() + ax.get_xticklabels() if t.get_text()]
        assert not any(a.overlaps(b) for a, b in itertools.combinations(boxes, 2)), ax.get_title()

    low = min(s["success_ci_low"] for s in summary.values())
    start, end = ax_rate.get_xlim()
    assert 0.0 < start < low and 1.0 <= end < 1.05  # zoomed onto the data, 1.0 in view
    texts = [t.get_text() for t in ax_rate.texts]
    for s in summary.values():
        assert f"{s['success_rate']:.3f} [{s['success_ci_low']:.3f}, {s['success_ci_high']:.3f}]" in texts
    # The error bars span the Wilson intervals: each errorbar's line collection from low to high.
    spans = sorted(tuple(np.round(seg[:, 0], 9)) for c in ax_rate.collections for seg in c.get_segments())
    assert spans == sorted((round(s["success_ci_low"], 9), round(s["success_ci_high"], 9)) for s in summary.values())

    paired = paired_with_baseline(RESULTS)
    assert (paired["zero"].wins, paired["zero"].losses) == (0, 4)
    assert (paired["lookahead"].wins, paired["lookahead"].losses) == (2, 1)
    pair_texts = " ".join(t.get_text() for t in ax_pair.texts)
    for name, p in paired.items():
        assert f"+{p.wins} / −{p.losses} vs eq. 13\np = {p.p_value:.2g}" in pair_texts, name
    assert "(the reference)" in pair_texts


def test_the_figure_without_the_baseline_says_so():
    results = {name: RESULTS[name] for name in ("lookahead", "ppo")}
    fig = make_figure({name: summarise(e) for name, e in results.items()}, results)
    assert "no eq. 13 baseline in this run" in [t.get_text() for t in fig.axes[1].texts]
    fig.savefig(io.BytesIO(), format="png")


def test_the_learned_policy_is_compared_with_every_hand_coded_one_the_strongest_first():
    results = synthetic({**{k: "".join("1" if e.success else "0" for e in v) for k, v in RESULTS.items()},
                         "repulsion": "0111111111111111111111111"})  # fmt: skip
    paired = learned_vs_hand_coded(results)
    assert list(paired) == ["repulsion", "lookahead", "baseline", "zero"]
    assert (paired["repulsion"].wins, paired["repulsion"].losses, paired["repulsion"].ties) == (1, 0, 24)
    assert (paired["lookahead"].wins, paired["lookahead"].losses) == (2, 0)
    assert (paired["zero"].wins, paired["zero"].losses) == (7, 0)
    assert learned_vs_hand_coded({k: v for k, v in results.items() if k != "ppo"}) == {}
