"""``trainers.curves``: the report's band figures stay legible with many methods."""

from __future__ import annotations

from torchrl_automaton.trainers.curves import ROWS, _band_colours, plot_bands


def test_the_first_ten_methods_get_ten_hues_and_light_shades_come_after():
    import matplotlib

    tab20 = matplotlib.colormaps["tab20"]
    colours = _band_colours(23)
    assert len(set(colours[:20])) == 20  # no repeat before the twenty-first method
    # tab20 stores (dark, light) pairs of one hue: the dark ones go first
    assert colours[:10] == [tab20(i) for i in range(0, 20, 2)]
    assert colours[10:20] == [tab20(i) for i in range(1, 20, 2)]
    assert colours[20:] == colours[:3]


def test_plot_bands_writes_a_png_for_a_dozen_methods(tmp_path):
    band = ([0, 100], [0.0, 1.0], [0.0, 0.5], [0.0, 1.0])
    path = tmp_path / "bands.png"
    plot_bands({f"method {i}": {metric: band for metric, _ in ROWS} for i in range(12)}, path, "twelve methods")
    assert path.read_bytes()[:4] == b"\x89PNG"
