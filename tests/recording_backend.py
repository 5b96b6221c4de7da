"""A matplotlib backend for tests of scripts: it draws off screen (Agg) and, where a
script calls ``pyplot.show()``, prints what would be shown (``shown: 1 figure(s), 3
axes``), so a test can tell a script that shows its figure from one that draws it
and ends with nothing on screen. Select it with
``MPLBACKEND=module://recording_backend`` and this folder on ``PYTHONPATH``.
"""

from matplotlib.backends.backend_agg import FigureCanvasAgg as FigureCanvas  # noqa: F401


def show(*args, **kwargs):
    import matplotlib.pyplot as plt

    numbers = plt.get_fignums()
    axes = sum(len(plt.figure(n).axes) for n in numbers)
    print(f"shown: {len(numbers)} figure(s), {axes} axes")
