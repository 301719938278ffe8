"""The pieces of ``make_graphical_models.py``, which draws docs/assets/graph_<name>.png.

Run as ``python benchmarks/make_graphical_models.py``, the script has
``benchmarks/`` as ``sys.path[0]``, so ``import graphical`` finds this package (the
tests put ``benchmarks/`` on the path through ``pythonpath`` in ``pyproject.toml``).

* :mod:`graphical.diagram` - the drawing conventions: :class:`Diagram` (nodes,
  edges, plates, the legend) and its sizes and colours.
* :mod:`graphical.figures` - one function per architecture's figure.
"""
