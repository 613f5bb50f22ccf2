"""The fixture-error plot: one panel per fixture that has an error of its own."""

from types import SimpleNamespace

import numpy as np

from vf_drake import plotting


def test_the_fixture_plot_leaves_out_fixtures_with_no_error_of_their_own(monkeypatch, tmp_path):
    saved = []
    monkeypatch.setattr(plotting, "save", lambda fig, path: saved.append(fig))
    t = np.linspace(0.0, 1.0, 11)
    log = SimpleNamespace(
        t=t,
        fixture_errors=np.column_stack([1e-4 * t, 0.0 * t, np.radians(0.1) * t]),
        meta={"fixtures": ["tip", "cap", "axis"], "fixture_units": ["mm", None, "deg"]},
    )
    plotting.plot_fixture_errors([log], tmp_path / "f.png")
    labels = [ax.get_ylabel() for ax in saved[0].axes]
    assert labels == ["tip (mm)", "axis (deg)"]
    np.testing.assert_allclose(saved[0].axes[1].lines[0].get_ydata()[-1], 0.1)  # rad → deg
